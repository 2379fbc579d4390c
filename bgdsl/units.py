"""Physical dimensions, SI quantities and unit parsing for bgdsl.

Contract
--------
* :class:`Dim` is an immutable, hashable exponent vector over the seven SI base dimensions
  (length, mass, time, current, temperature, substance, luminosity) with :class:`fractions.Fraction`
  exponents, so ``Dim ** Fraction(1, 2)`` (a square root) is exact.  Angle is dimensionless (the
  radian is ``m/m``), exactly as in pint, so an angular velocity has the dimension ``1/s``.
* :class:`Quantity` is an immutable ``(value, dim)`` pair whose value is always in coherent SI units.
  Adding, subtracting or comparing quantities of different dimension raises :class:`DimensionError`.
* :func:`parse_unit` turns unit text (``"mm^2/s"``, ``"rad/(N*m)"``, ``"degC"``, ``"%"`` …) into
  ``(factor, dim, offset)`` such that ``si_value = value * factor + offset``.  It raises
  :class:`UnitError` -- and nothing else -- for any text that is not a physical SI-convertible unit.
  The text is checked against a character whitelist and parsed by a small grammar of our own; pint
  only ever sees single, already validated unit names, never arbitrary text.  Results are cached per
  text because models repeat the same handful of units thousands of times.
* The pint registry is built lazily on first use (importing this module neither imports pint nor
  builds a registry).
* :data:`DOMAINS` maps each supported bond-graph energy domain to its power-conjugate
  ``(effort, flow)`` dimensions, with ``effort * flow == POWER`` for every entry.
  :func:`element_param_dims` gives the dimension of the linear constitutive parameter (and initial
  state, for storage elements) of the one-port element kinds.

Unit text grammar (``^`` and ``**`` both mean power; juxtaposition ``kg m`` means ``kg*m``)::

    unit     := "1" | "1" "/" product | product
    product  := power (("*" | "/" | <juxtaposition>) power)*      (left associative)
    power    := atom [("^" | "**") exponent]
    atom     := NAME | "%" | "(" product ")"
    exponent := ["-"] NUMBER | "(" ["-"] NUMBER ["/" NUMBER] ")"

Numbers are allowed only as exponents and as the leading ``1`` of ``1/...``: ``"2*m"`` is a
number, not a unit, and is rejected.
"""

from __future__ import annotations

import difflib
import functools
import math
import re
from dataclasses import dataclass
from fractions import Fraction
from typing import TYPE_CHECKING, Any, cast

if TYPE_CHECKING:  # pragma: no cover - typing only; pint is imported lazily at run time
    import pint

__all__ = [
    "ACCELERATION",
    "ANGULAR_VELOCITY",
    "AREA",
    "CHARGE",
    "CURRENT",
    "DIMENSIONLESS",
    "DOMAINS",
    "ENERGY",
    "FORCE",
    "LENGTH",
    "LUMINOSITY",
    "MASS",
    "POWER",
    "PRESSURE",
    "SUBSTANCE",
    "TEMPERATURE",
    "TIME",
    "TORQUE",
    "VELOCITY",
    "VOLTAGE",
    "VOLUME",
    "VOLUME_FLOW",
    "Dim",
    "DimensionError",
    "Quantity",
    "UnitError",
    "element_param_dims",
    "format_si",
    "parse_unit",
    "quantity",
]


# --------------------------------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------------------------------


class DimensionError(Exception):
    """An operation combined quantities whose dimensions are incompatible (e.g. ``N + m/s``)."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class UnitError(Exception):
    """Unit text is not a valid physical unit.

    ``message`` says what is wrong; ``hint`` is an optional suggestion such as
    ``"did you mean `rpm`?"`` (``None`` when there is nothing useful to suggest).
    """

    def __init__(self, message: str, hint: str | None = None) -> None:
        super().__init__(message if hint is None else f"{message} ({hint})")
        self.message = message
        self.hint = hint


# --------------------------------------------------------------------------------------------------
# Exponents
# --------------------------------------------------------------------------------------------------

# Denominator bound for rational exponents: covers sqrt, cube roots, ... and the 1/12 of musical /
# empirical laws, while rejecting floats such as 0.3183 that are clearly not an intended root.
_MAX_DENOMINATOR = 12
_EXPONENT_TOLERANCE = 1e-12


def _as_exponent(x: int | float | Fraction) -> Fraction:
    """Return ``x`` as an exact Fraction.

    ints and Fractions are exact already.  A float ``x`` must be a simple fraction: with
    ``r = Fraction(x).limit_denominator(12)`` we require ``|r - x| <= 1e-12``, else DimensionError
    (``0.5`` -> 1/2 is a square root; ``0.3183`` is not a meaningful power of a dimension).
    """
    if isinstance(x, Fraction):
        return x
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise DimensionError(f"exponent must be a real number, got {type(x).__name__}")
    if isinstance(x, int):
        return Fraction(x)
    if not math.isfinite(x):
        raise DimensionError(f"exponent {x} is not finite")
    frac = Fraction(x).limit_denominator(_MAX_DENOMINATOR)
    if abs(float(frac) - x) > _EXPONENT_TOLERANCE:
        raise DimensionError(
            f"exponent {x!r} is not a simple fraction (denominator <= {_MAX_DENOMINATOR}); "
            "a dimensioned quantity can only be raised to such a power"
        )
    return frac


# --------------------------------------------------------------------------------------------------
# Dim
# --------------------------------------------------------------------------------------------------

_FIELDS = ("length", "mass", "time", "current", "temperature", "substance", "luminosity")
# Display order of base_form(): conventional kg*m^2/s^2 rather than storage order m^2*kg/s^2.
_DISPLAY = ((1, "kg"), (0, "m"), (2, "s"), (3, "A"), (4, "K"), (5, "mol"), (6, "cd"))


@dataclass(frozen=True, slots=True)
class Dim:
    """Physical dimension L^a M^b T^c I^d Θ^e N^f J^g as an exponent vector of Fractions.

    ``Dim(length=1, time=-1)`` is a velocity.  Multiplication adds exponent vectors, division
    subtracts them and ``d ** r`` scales them by ``r``; so the algebra is that of a vector space
    over the rationals, and equality/hashing are those of the exponent tuple.
    """

    # Annotated as Fraction | int so that Dim(length=1) type-checks; __post_init__ stores Fractions.
    length: Fraction | int = 0
    mass: Fraction | int = 0
    time: Fraction | int = 0
    current: Fraction | int = 0
    temperature: Fraction | int = 0
    substance: Fraction | int = 0
    luminosity: Fraction | int = 0

    def __post_init__(self) -> None:
        # Normalise ints/floats to Fraction so that equal dimensions compare and hash equal.
        for name in _FIELDS:
            object.__setattr__(self, name, _as_exponent(getattr(self, name)))

    @classmethod
    def from_exponents(cls, exponents: tuple[Fraction | int, ...]) -> Dim:
        """Build from a 7-tuple ordered length, mass, time, current, temperature, substance, luminosity."""
        if len(exponents) != len(_FIELDS):
            raise ValueError(f"expected {len(_FIELDS)} exponents, got {len(exponents)}")
        return cls(*(Fraction(e) for e in exponents))

    @property
    def exponents(self) -> tuple[Fraction, ...]:
        """The exponent vector in base-dimension order."""
        # __post_init__ has normalised every field to Fraction.
        return cast("tuple[Fraction, ...]", (self.length, self.mass, self.time, self.current,
                                              self.temperature, self.substance, self.luminosity))

    @property
    def is_dimensionless(self) -> bool:
        """True iff every exponent is zero (angles, ratios, percentages)."""
        return not any(self.exponents)

    def __mul__(self, other: Dim) -> Dim:
        if not isinstance(other, Dim):
            return NotImplemented
        return Dim.from_exponents(tuple(a + b for a, b in zip(self.exponents, other.exponents)))

    def __truediv__(self, other: Dim) -> Dim:
        if not isinstance(other, Dim):
            return NotImplemented
        return Dim.from_exponents(tuple(a - b for a, b in zip(self.exponents, other.exponents)))

    def __pow__(self, power: int | float | Fraction) -> Dim:
        p = _as_exponent(power)
        return Dim.from_exponents(tuple(a * p for a in self.exponents))

    def __str__(self) -> str:
        named = _NAMED_DIMS.get(self)
        return named if named is not None else self.base_form()

    def __repr__(self) -> str:
        return f"Dim({self})"

    def in_words(self) -> str:
        """For messages: "dimensionless", or "in <unit>" (`str(dim)` stays valid unit text, "1")."""
        return "dimensionless" if self.is_dimensionless else f"in {self}"

    def base_form(self) -> str:
        """Render in SI base units, numerator first: ``kg*m^2/s^2``, ``1/(kg*m^2)``."""
        num: list[str] = []
        den: list[str] = []
        exponents = self.exponents
        for index, symbol in _DISPLAY:
            exp = exponents[index]
            if exp > 0:
                num.append(symbol + _fmt_exp(exp))
            elif exp < 0:
                den.append(symbol + _fmt_exp(-exp))
        if not num and not den:
            return "1"
        top = "*".join(num) if num else "1"
        if not den:
            return top
        bottom = den[0] if len(den) == 1 else "(" + "*".join(den) + ")"
        return f"{top}/{bottom}"


def _fmt_exp(exp: Fraction) -> str:
    """``^2`` for 2, ``^(1/2)`` for 1/2, nothing for 1 (the form parse_unit reads back)."""
    if exp == 1:
        return ""
    if exp.denominator == 1:
        return f"^{exp.numerator}"
    return f"^({exp.numerator}/{exp.denominator})"


DIMENSIONLESS = Dim()
LENGTH = Dim(length=1)
MASS = Dim(mass=1)
TIME = Dim(time=1)
CURRENT = Dim(current=1)
TEMPERATURE = Dim(temperature=1)
SUBSTANCE = Dim(substance=1)
LUMINOSITY = Dim(luminosity=1)

AREA = LENGTH**2
VOLUME = LENGTH**3
VELOCITY = LENGTH / TIME
ACCELERATION = VELOCITY / TIME
FORCE = MASS * ACCELERATION
ENERGY = FORCE * LENGTH
TORQUE = FORCE * LENGTH  # same dimension as energy: the radian that tells them apart is dimensionless
POWER = ENERGY / TIME
ANGULAR_VELOCITY = DIMENSIONLESS / TIME  # rad/s == 1/s since the radian is dimensionless
PRESSURE = FORCE / AREA
VOLUME_FLOW = VOLUME / TIME
CHARGE = CURRENT * TIME
VOLTAGE = POWER / CURRENT

# Display names for dimensions, checked in order so the first name given to a Dim wins.  Only exact
# matches are used; anything else falls back to Dim.base_form().  1/s is shown as rad/s because in a
# bond graph it is almost always a rotational flow.  Every name here must parse back to its Dim
# (tested), so the strings double as valid unit text.
_NAMED_DIM_LIST: tuple[tuple[Dim, str], ...] = (
    (DIMENSIONLESS, "1"),
    (LENGTH, "m"), (MASS, "kg"), (TIME, "s"), (CURRENT, "A"), (TEMPERATURE, "K"),
    (SUBSTANCE, "mol"), (LUMINOSITY, "cd"),
    (FORCE, "N"), (TORQUE, "N*m"), (POWER, "W"), (PRESSURE, "Pa"), (VOLTAGE, "V"), (CHARGE, "C"),
    (VELOCITY, "m/s"), (ANGULAR_VELOCITY, "rad/s"), (ACCELERATION, "m/s^2"),
    (DIMENSIONLESS / TIME**2, "rad/s^2"),
    (AREA, "m^2"), (VOLUME, "m^3"), (VOLUME_FLOW, "m^3/s"),
    # Constitutive parameters and states of the supported domains (see element_param_dims).
    (FORCE / LENGTH, "N/m"), (LENGTH / FORCE, "m/N"), (FORCE * TIME / LENGTH, "N*s/m"),
    (FORCE * TIME, "N*s"),
    (TORQUE * TIME, "N*m*s"), (DIMENSIONLESS / TORQUE, "rad/(N*m)"), (MASS * AREA, "kg*m^2"),
    (VOLTAGE / CURRENT, "ohm"), (CHARGE / VOLTAGE, "F"), (VOLTAGE * TIME / CURRENT, "H"),
    (VOLTAGE * TIME, "Wb"), (CURRENT / VOLTAGE, "S"),
    (PRESSURE * TIME / VOLUME, "Pa*s/m^3"), (VOLUME / PRESSURE, "m^3/Pa"),
    (PRESSURE * TIME**2 / VOLUME, "Pa*s^2/m^3"), (PRESSURE * TIME, "Pa*s"),
    (MASS / VOLUME, "kg/m^3"), (AREA / TIME, "m^2/s"), (FORCE / VELOCITY**2, "N*s^2/m^2"),
)
_NAMED_DIMS: dict[Dim, str] = {}
for _dim, _name in _NAMED_DIM_LIST:
    _NAMED_DIMS.setdefault(_dim, _name)
del _dim, _name


# --------------------------------------------------------------------------------------------------
# Quantity
# --------------------------------------------------------------------------------------------------

def _coerce(x: Any) -> Quantity | None:
    """Plain real numbers are dimensionless quantities; anything else is not a Quantity operand."""
    if isinstance(x, Quantity):
        return x
    if isinstance(x, (int, float)) and not isinstance(x, bool):
        return Quantity(float(x), DIMENSIONLESS)
    return None


@dataclass(frozen=True, slots=True)
class Quantity:
    """A value in coherent SI units together with its dimension.

    ``a + b`` and ``a - b`` require ``a.dim == b.dim``; ``a * b`` has dimension ``a.dim * b.dim``;
    ``a ** r`` needs a dimensionless ``r`` and has dimension ``a.dim ** r`` (``r`` must be a simple
    fraction unless ``a`` is dimensionless).  Plain numbers act as dimensionless quantities.
    """

    value: float
    dim: Dim = DIMENSIONLESS

    def _same_dim(self, other: Quantity, verb: str) -> None:
        if self.dim != other.dim:
            raise DimensionError(f"cannot {verb} {_named(self.dim)} and {_named(other.dim)}")

    def __add__(self, other: Quantity | float) -> Quantity:
        o = _coerce(other)
        if o is None:
            return NotImplemented
        self._same_dim(o, "add")
        return Quantity(self.value + o.value, self.dim)

    def __radd__(self, other: float) -> Quantity:
        o = _coerce(other)
        if o is None:
            return NotImplemented
        return o.__add__(self)

    def __sub__(self, other: Quantity | float) -> Quantity:
        o = _coerce(other)
        if o is None:
            return NotImplemented
        self._same_dim(o, "subtract")
        return Quantity(self.value - o.value, self.dim)

    def __rsub__(self, other: float) -> Quantity:
        o = _coerce(other)
        if o is None:
            return NotImplemented
        return o.__sub__(self)

    def __mul__(self, other: Quantity | float) -> Quantity:
        o = _coerce(other)
        if o is None:
            return NotImplemented
        return Quantity(self.value * o.value, self.dim * o.dim)

    def __rmul__(self, other: float) -> Quantity:
        return self.__mul__(other)

    def __truediv__(self, other: Quantity | float) -> Quantity:
        o = _coerce(other)
        if o is None:
            return NotImplemented
        return Quantity(self.value / o.value, self.dim / o.dim)

    def __rtruediv__(self, other: float) -> Quantity:
        o = _coerce(other)
        if o is None:
            return NotImplemented
        return o.__truediv__(self)

    def __pow__(self, exponent: Quantity | float) -> Quantity:
        e = _coerce(exponent)
        if e is None:
            return NotImplemented
        if not e.dim.is_dimensionless:
            raise DimensionError(f"exponent must be dimensionless, got {e.dim}")
        # A dimensioned base needs an exponent that keeps the dimension rational; a dimensionless
        # base (a ratio) can be raised to any real power.
        dim = self.dim if self.dim.is_dimensionless else self.dim ** _as_exponent(e.value)
        # math.pow keeps the result real: a negative base with a fractional power is a ValueError
        # here rather than a silent complex number.
        return Quantity(math.pow(self.value, e.value), dim)

    def __rpow__(self, base: float) -> Quantity:
        b = _coerce(base)
        if b is None:
            return NotImplemented
        return b.__pow__(self)

    def __neg__(self) -> Quantity:
        return Quantity(-self.value, self.dim)

    def __pos__(self) -> Quantity:
        return self

    def __abs__(self) -> Quantity:
        return Quantity(abs(self.value), self.dim)

    def _cmp_value(self, other: Quantity | float) -> float | None:
        o = _coerce(other)
        if o is None:
            return None
        self._same_dim(o, "compare")
        return o.value

    def __lt__(self, other: Quantity | float) -> bool:
        v = self._cmp_value(other)
        return NotImplemented if v is None else self.value < v

    def __le__(self, other: Quantity | float) -> bool:
        v = self._cmp_value(other)
        return NotImplemented if v is None else self.value <= v

    def __gt__(self, other: Quantity | float) -> bool:
        v = self._cmp_value(other)
        return NotImplemented if v is None else self.value > v

    def __ge__(self, other: Quantity | float) -> bool:
        v = self._cmp_value(other)
        return NotImplemented if v is None else self.value >= v

    def isclose(self, other: Quantity | float, rel_tol: float = 1e-9, abs_tol: float = 0.0) -> bool:
        """``math.isclose`` on the SI values; DimensionError if the dimensions differ."""
        v = self._cmp_value(other)
        if v is None:
            raise TypeError(f"cannot compare Quantity with {type(other).__name__}")
        return math.isclose(self.value, v, rel_tol=rel_tol, abs_tol=abs_tol)

    def to(self, unit: str) -> float:
        """The value expressed in ``unit``: ``(si - offset) / factor``; DimensionError on mismatch."""
        factor, dim, offset = parse_unit(unit)
        if dim != self.dim:
            raise DimensionError(f"cannot convert {_named(self.dim)} to `{unit}` ({_named(dim)})")
        return (self.value - offset) / factor

    def __str__(self) -> str:
        return format_si(self.value, self.dim)


def quantity(value: float, unit: str | None) -> Quantity:
    """``Quantity(value * factor + offset, dim)`` for ``unit``; ``None`` means dimensionless."""
    if unit is None:
        return Quantity(float(value), DIMENSIONLESS)
    factor, dim, offset = parse_unit(unit)
    return Quantity(value * factor + offset, dim)


def format_si(value: float, dim: Dim) -> str:
    """Render an SI value with its unit: ``format_si(0.1, LENGTH) == "0.1 m"`` (12 significant digits)."""
    number = f"{value:.12g}"
    return number if dim.is_dimensionless else f"{number} {dim}"


# --------------------------------------------------------------------------------------------------
# Unit parsing
# --------------------------------------------------------------------------------------------------

_MAX_TEXT_LENGTH = 200  # no real unit is longer; bounds parsing work and cache entry size
_MAX_ABS_EXPONENT = 12  # m^13 is a typo, and huge powers would overflow the factor

# Whitelist: ASCII letters and digits, `_ * / ^ ( ) - . %`, space, and the unit symbols µ (micro
# sign), ° and Ω (Greek capital omega).  Look-alike code points (Greek mu, the Ohm sign) are mapped
# onto these first, see _LOOKALIKES.
_ALLOWED = re.compile(r"[A-Za-z0-9_*/^()\-.%µ°Ω ]*")
_LOOKALIKES = str.maketrans({"\u03bc": "µ", "\u2126": "Ω"})
_TOKEN = re.compile(
    r"(?P<space> +)"
    r"|(?P<name>[A-Za-z_µ°Ω][A-Za-z0-9_µ°Ω]*)"
    r"|(?P<number>[0-9]+(?:\.[0-9]+)?)"
    r"|(?P<op>\*\*|[*/^()\-%])"
)
_NAME_WITH_POWER = re.compile(r"([A-Za-z_µ°Ω]+?)([0-9]+)")

# pint base units of the SI "mks" system and the base dimension each stands for.  The radian is a
# pint base unit but dimensionless; any other base unit (bit, count, pixel, ...) is not physical SI.
_SI_BASE_UNITS: dict[str, str | None] = {
    "meter": "length",
    "kilogram": "mass",
    "second": "time",
    "ampere": "current",
    "kelvin": "temperature",
    "mole": "substance",
    "candela": "luminosity",
    "radian": None,
}

# Names pint accepts but that an engineer almost certainly did not mean: pint reads "Nm" as
# `number_meter` and strips a plural "s" from "Pas" (→ pascal).
_MISLEADING: dict[str, str] = {
    "Nm": "N*m",
    "kNm": "kN*m",
    "mNm": "mN*m",
    "Nms": "N*m*s",
    "Pas": "Pa*s",
    "cfm": "ft^3/min",
}

# Common prefixed units added to pint's (unprefixed) name list for did-you-mean suggestions.
_COMMON_UNITS = (
    "m", "mm", "cm", "km", "um", "kg", "g", "s", "ms", "min", "h", "N", "kN", "N*m", "W", "kW", "MW",
    "J", "kJ", "Pa", "kPa", "MPa", "GPa", "bar", "mbar", "V", "kV", "mV", "A", "mA", "ohm", "F", "H",
    "Hz", "rpm", "rad", "deg", "K", "degC", "L", "mol",
)


@functools.cache
def _registry() -> pint.UnitRegistry:
    """The shared pint registry, built (and pint imported) on first use only."""
    import pint

    return pint.UnitRegistry()


@functools.cache
def _candidate_names() -> tuple[str, ...]:
    names = {str(n) for n in _registry()}
    names.update(_COMMON_UNITS)
    return tuple(sorted(names))


@functools.lru_cache(maxsize=1024)
def _suggest(name: str) -> str | None:
    """A did-you-mean hint for an unknown unit name, or None."""
    m = _NAME_WITH_POWER.fullmatch(name)
    if m is not None and _known(m.group(1)):
        return f"did you mean `{m.group(1)}^{m.group(2)}`?"
    candidates = _candidate_names()
    matches = difflib.get_close_matches(name, candidates, n=8, cutoff=0.6)
    lower = [c for c in candidates if c.lower() == name.lower()]
    if not matches and not lower:
        return None

    # Rank beyond difflib's ratio: a case-only difference ("RPM") or a transposition ("rmp") is the
    # likeliest typo, and an everyday engineering unit beats an obscure one at equal similarity.
    def score(c: str) -> float:
        s = difflib.SequenceMatcher(None, name, c).ratio()
        if c.lower() == name.lower():
            s += 1.0
        if sorted(c) == sorted(name):
            s += 0.2
        if c in _COMMON_UNITS:
            s += 0.05
        return s

    best = max([*lower, *matches], key=lambda c: (score(c), c))
    return f"did you mean `{best}`?"


def _known(name: str) -> bool:
    try:
        _registry().Unit(name)
    except Exception:
        return False
    return True


@dataclass(frozen=True, slots=True)
class _Atom:
    """One unit name resolved through pint: si = value * factor + offset."""

    factor: float
    dim: Dim
    offset: float


@functools.lru_cache(maxsize=1024)
def _lookup(name: str) -> _Atom:
    """Resolve a single validated unit name with pint; raise UnitError for anything unusable."""
    if name in _MISLEADING:
        raise UnitError(f"ambiguous unit `{name}`", hint=f"write `{_MISLEADING[name]}`")
    if name.startswith("_"):
        # No pint unit starts with "_"; refusing dunder-like names keeps them away from pint entirely.
        raise UnitError(f"unknown unit `{name}`")
    import pint

    ureg = _registry()
    try:
        unit = ureg.Unit(name)
    except pint.UndefinedUnitError:
        raise UnitError(f"unknown unit `{name}`", hint=_suggest(name)) from None
    except Exception as exc:  # pint raises many types (ValueError, OffsetUnitCalculusError, ...)
        raise UnitError(f"invalid unit `{name}`: {exc}") from None
    if "number_meter" in str(unit):
        raise UnitError(f"ambiguous unit `{name}` (pint reads it as {unit})",
                        hint="write `N*m` for newton metre")

    try:
        # Convert 0, 1 and 2 units to SI base units: the offset is si(0), the factor si(1) - si(0),
        # and si(2) checks the conversion is affine (logarithmic units such as dB are not).
        q0 = ureg.Quantity(0.0, unit).to_base_units()
        q1 = ureg.Quantity(1.0, unit).to_base_units()
        q2 = ureg.Quantity(2.0, unit).to_base_units()
        offset = float(q0.magnitude)
        base_items = cast("list[tuple[str, float]]", list(q1.unit_items()))  # pint types exponents as any number
        si1, si2 = float(q1.magnitude), float(q2.magnitude)
    except Exception as exc:
        raise UnitError(f"cannot convert unit `{name}` to SI: {exc}") from None

    exponents = dict.fromkeys(_FIELDS, Fraction(0))
    for base, exp in base_items:
        if base not in _SI_BASE_UNITS:
            raise UnitError(f"`{name}` is not a physical SI unit (it is measured in `{base}`)")
        field = _SI_BASE_UNITS[base]
        if field is not None:
            exponents[field] += Fraction(exp).limit_denominator(_MAX_DENOMINATOR)
    dim = Dim(**exponents)

    if offset == 0.0:
        factor = si1
    else:
        # For an offset unit si(1) - si(0) is inexact (274.15 - 273.15); pint's root-unit scale is
        # exact and, for temperatures, already in the SI base unit kelvin.
        factor = si1 - offset
        root_factor, _ = cast("tuple[float, object]", ureg.get_root_units(unit))  # pint: any number type
        if math.isclose(float(root_factor), factor, rel_tol=1e-9):
            factor = float(root_factor)
    if not math.isclose(si2 - offset, 2.0 * factor, rel_tol=1e-9, abs_tol=0.0):
        raise UnitError(f"`{name}` is not a linear unit (logarithmic units are not supported)")
    if not (math.isfinite(factor) and factor > 0 and math.isfinite(offset)):
        raise UnitError(f"unit `{name}` has an unusable conversion factor")
    return _Atom(factor, dim, offset)


class _Parser:
    """Recursive-descent parser for the grammar in the module docstring.

    Evaluates as it parses, producing (factor, dim) for the whole expression; offset units are only
    legal as the entire text, which parse_unit handles before calling this.
    """

    def __init__(self, text: str, tokens: list[tuple[str, str]]) -> None:
        self.text = text
        self.tokens = tokens
        self.pos = 0

    def _peek(self) -> tuple[str, str] | None:
        return self.tokens[self.pos] if self.pos < len(self.tokens) else None

    def _error(self, what: str, hint: str | None = None) -> UnitError:
        return UnitError(f"invalid unit `{self.text}`: {what}", hint=hint)

    def _next(self) -> tuple[str, str]:
        tok = self._peek()
        if tok is None:
            raise self._error("unexpected end of unit")
        self.pos += 1
        return tok

    def parse(self) -> tuple[float, Dim]:
        first = self._peek()
        if first is not None and first[0] == "number":
            # The only number allowed outside an exponent: a leading "1", alone or as "1/...".
            if first[1] != "1":
                raise self._error(f"number factor `{first[1]}` (a unit must not contain numbers)")
            self.pos += 1
            nxt = self._peek()
            if nxt is None:
                return 1.0, DIMENSIONLESS
            if nxt != ("op", "/"):
                raise self._error(f"number `1` followed by `{nxt[1]}` (a unit must not contain numbers "
                                  "except exponents and a leading `1/`)")
            result = self._product(1.0, DIMENSIONLESS)
        else:
            factor, dim = self._power()
            result = self._product(factor, dim)
        tok = self._peek()
        if tok is not None:
            raise self._error(f"unexpected `{tok[1]}`")
        return result

    def _product(self, factor: float, dim: Dim) -> tuple[float, Dim]:
        while True:
            tok = self._peek()
            if tok is None or tok == ("op", ")"):
                return factor, dim
            if tok in (("op", "*"), ("op", "/")):
                self.pos += 1
                f, d = self._power()
                if tok[1] == "*":
                    factor, dim = factor * f, dim * d
                else:
                    factor, dim = factor / f, dim / d
            elif tok[0] == "name" or tok in (("op", "("), ("op", "%")):
                f, d = self._power()  # juxtaposition, as in pint: "kg m" == "kg*m"
                factor, dim = factor * f, dim * d
            elif tok[0] == "number":
                raise self._error(f"number factor `{tok[1]}` (a unit must not contain numbers)",
                                  hint="write powers as `m^2`")
            else:
                raise self._error(f"unexpected `{tok[1]}`")

    def _power(self) -> tuple[float, Dim]:
        factor, dim = self._atom()
        tok = self._peek()
        if tok in (("op", "^"), ("op", "**")):
            self.pos += 1
            exp = self._exponent()
            factor, dim = factor ** float(exp), dim**exp
        return factor, dim

    def _atom(self) -> tuple[float, Dim]:
        kind, value = self._next()
        if kind == "name":
            atom = _lookup(value)
            if atom.offset != 0.0:
                raise _offset_error(value)
            return atom.factor, atom.dim
        if (kind, value) == ("op", "%"):
            # Percent handled here rather than by pint, whose parser does not reliably accept "%".
            return 0.01, DIMENSIONLESS
        if (kind, value) == ("op", "("):
            if self._peek() == ("op", ")"):
                raise self._error("empty parentheses")
            result = self._product(*self._power())
            if self._next() != ("op", ")"):
                raise self._error("missing `)`")
            return result
        if kind == "number":
            raise self._error(f"number factor `{value}` (a unit must not contain numbers)")
        raise self._error(f"unexpected `{value}`")

    def _exponent(self) -> Fraction:
        paren = self._peek() == ("op", "(")
        if paren:
            self.pos += 1
        sign = 1
        tok = self._next()
        if tok == ("op", "-"):
            sign = -1
            tok = self._next()
        if tok[0] != "number":
            raise self._error(f"expected a number after `^`, got `{tok[1]}`")
        exp = Fraction(tok[1])  # exact for decimal text such as "0.5"
        if paren:
            if self._peek() == ("op", "/"):
                self.pos += 1
                den = self._next()
                if den[0] != "number" or Fraction(den[1]) == 0:
                    raise self._error("bad fractional exponent")
                exp /= Fraction(den[1])
            if self._next() != ("op", ")"):
                raise self._error("missing `)` after exponent")
        exp *= sign
        if abs(exp) > _MAX_ABS_EXPONENT or exp.denominator > _MAX_DENOMINATOR:
            raise self._error(f"exponent {exp} out of range (|p| <= {_MAX_ABS_EXPONENT}, "
                              f"denominator <= {_MAX_DENOMINATOR})")
        return exp


def _offset_error(name: str) -> UnitError:
    delta = f"delta_{name}"
    if not _known(delta):
        delta = "delta_degC"
    return UnitError(
        f"offset unit `{name}` can only be used on its own, not inside a compound unit",
        hint=f"use `K` or `{delta}` for temperature differences",
    )


def _tokenize(text: str) -> list[tuple[str, str]]:
    tokens: list[tuple[str, str]] = []
    pos = 0
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None:
            raise UnitError(f"invalid unit `{text}`: unexpected `{text[pos]}`",
                            hint="use `*` for products" if text[pos] == "." else None)
        pos = m.end()
        kind = m.lastgroup
        assert kind is not None
        if kind != "space":
            tokens.append((kind, m.group()))
    return tokens


@functools.lru_cache(maxsize=4096)
def parse_unit(text: str) -> tuple[float, Dim, float]:
    """Parse unit text into ``(factor, dim, offset)`` with ``si = value * factor + offset``.

    ``parse_unit("rpm") == (2π/60, 1/s, 0.0)``; ``parse_unit("degC") == (1.0, K, 273.15)``.
    Raises :class:`UnitError` -- never any other exception -- if the text is not a unit.  Results
    are cached per text (failures are not cached, but they are rare and fail fast).
    """
    try:
        return _parse_unit_uncached(text)
    except UnitError:
        raise
    except Exception as exc:  # defence in depth: no stray exception type may escape
        raise UnitError(f"invalid unit `{text}`: {type(exc).__name__}: {exc}") from None


def _parse_unit_uncached(text: str) -> tuple[float, Dim, float]:
    if not isinstance(text, str):
        raise UnitError(f"unit must be text, got {type(text).__name__}")
    if len(text) > _MAX_TEXT_LENGTH:
        raise UnitError(f"unit text is too long ({len(text)} > {_MAX_TEXT_LENGTH} characters)")
    text = text.translate(_LOOKALIKES)
    stripped = text.strip(" ")
    if not stripped:
        raise UnitError("empty unit", hint="use `1` for a dimensionless quantity")
    if not _ALLOWED.fullmatch(stripped):
        bad = next(c for c in stripped if not _ALLOWED.fullmatch(c))
        raise UnitError(f"invalid character `{bad}` in unit `{stripped}`",
                        hint="use `*` for products" if bad in "·⋅×" else None)
    tokens = _tokenize(stripped)
    if len(tokens) == 1 and tokens[0][0] == "name":
        # A lone name is the only place an offset unit (degC, degF) is meaningful.
        atom = _lookup(tokens[0][1])
        return atom.factor, atom.dim, atom.offset
    factor, dim = _Parser(stripped, tokens).parse()
    if not (math.isfinite(factor) and factor > 0):
        raise UnitError(f"unit `{stripped}` has a conversion factor out of range")
    return factor, dim, 0.0


# --------------------------------------------------------------------------------------------------
# Bond-graph domains
# --------------------------------------------------------------------------------------------------

# effort * flow == POWER for each entry.  Thermal is deliberately absent: temperature x entropy flow
# is power-conjugate but entropy flow is awkward to specify, and the common temperature x heat-flow
# pseudo-bond is not power-conjugate (its product is W*K), so neither fits these dimension rules yet.
DOMAINS: dict[str, tuple[Dim, Dim]] = {
    "rotational": (TORQUE, ANGULAR_VELOCITY),
    "translational": (FORCE, VELOCITY),
    "electrical": (VOLTAGE, CURRENT),
    "hydraulic": (PRESSURE, VOLUME_FLOW),
}


def element_param_dims(kind: str, effort: Dim, flow: Dim) -> dict[str, Dim]:
    """Expected dimensions of a one-port element's linear parameter (and initial state).

    With effort ``e``, flow ``f``, displacement ``q = ∫f dt`` and momentum ``p = ∫e dt``:

    * ``Se``: ``e = param``                → ``[e]``
    * ``Sf``: ``f = param``                → ``[f]``
    * ``R``:  ``e = param * f``            → ``[e]/[f]``
    * ``C``:  ``q = param * e`` (compliance) → ``[f]*T/[e]``, state ``q0``: ``[f]*T``
    * ``I``:  ``p = param * f`` (inertance)  → ``[e]*T/[f]``, state ``p0``: ``[e]*T``

    Other kinds (TF, GY, junctions) have no entry here and give ``{}``.
    """
    if kind == "Se":
        return {"param": effort}
    if kind == "Sf":
        return {"param": flow}
    if kind == "R":
        return {"param": effort / flow}
    if kind == "C":
        return {"param": flow * TIME / effort, "q0": flow * TIME}
    if kind == "I":
        return {"param": effort * TIME / flow, "p0": effort * TIME}
    return {}


def _named(dim: Dim) -> str:
    """A dimension as a message names it: its unit text, or "a dimensionless number" (never "1")."""
    return "a dimensionless number" if dim.is_dimensionless else str(dim)
