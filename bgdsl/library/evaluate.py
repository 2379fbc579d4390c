"""Direct evaluation of a loss law at one operating point, without a model.

Contract: an `Evaluator` names a component type (`Bearing`) and its built-in (`bearing.skf`),
declares its operating-point keys (`Key`: SI unit, default, meaning; a key with `unit=None` takes
text) and holds one function from the resolved values (SI floats and strings) to an `Evaluation`:
the loss moment or force, its parts and the power loss, each a `Part` in SI with the unit it is
shown in. `register(evaluator)` adds one; `evaluator(name)` finds it by either name.

`evaluate(name, **values)` is the Python entry: each value is an SI float or a text with its unit
(`"1500 rpm"`, `"3 kN"`); a key left out takes its default. Errors raise `EvaluationError` with
the offending key (`key`, None for the law as a whole) and a `help` line; nothing is printed.
The CLI (`bgdsl components TYPE --at "…"`, bgdsl/library/operating_point.py) turns the same
errors into diagnostics.

Built in: `Bearing` (the SKF model of `bearing.skf`, bgdsl/library/bearing.py) and `Seal` (the
ISO/TR 14179-2 lip seal of `seal.lip`, bgdsl/library/seal.py). A gear mesh or a motor map is added
by registering one more `Evaluator` whose function calls its module's law.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from bgdsl.units import UnitError, parse_unit


class EvaluationError(ValueError):
    """A value the law cannot use; `key` names it (None: the combination), `help` may suggest one."""

    def __init__(self, message: str, key: str | None = None, help: str | None = None, code: str = "EU030"):
        super().__init__(message)
        self.message, self.key, self.help, self.code = message, key, help, code


@dataclass(frozen=True)
class Key:
    """One operating-point key: `unit` is the SI unit of a number (None: text), `shown` the unit in
    which a user usually gives it; `default` None without `required`: the law's own default."""

    name: str
    unit: str | None
    default: float | str | None
    doc: str
    shown: str | None = None
    choices: tuple[str, ...] = ()
    required: bool = False


@dataclass(frozen=True)
class Part:
    """One result: `value` in SI (`unit`), printed in `shown` (a unit of the same dimension)."""

    label: str
    symbol: str
    value: float
    unit: str
    shown: str

    def text(self) -> str:
        factor = parse_unit(self.shown)[0]
        return f"{self.value / factor:.6g} {self.shown}"


@dataclass(frozen=True)
class Evaluation:
    """The result of a law at an operating point: a title line, the parts, the total and the power."""

    title: str
    parts: tuple[Part, ...]

    def __getitem__(self, symbol: str) -> Part:
        for p in self.parts:
            if p.symbol == symbol:
                return p
        raise KeyError(symbol)

    def text(self) -> str:
        width = max(len(p.label) for p in self.parts)
        sym = max(len(p.symbol) for p in self.parts)
        return "\n".join([self.title] + [f"  {p.label:<{width}}  {p.symbol:<{sym}} = {p.text()}"
                                         for p in self.parts]) + "\n"


@dataclass(frozen=True)
class Evaluator:
    """A loss law evaluable at one point: `law(values)` with every key resolved (SI / text)."""

    name: str  # the component type, e.g. Bearing
    builtin: str  # the implementation, e.g. bearing.skf
    keys: tuple[Key, ...]
    law: Callable[[dict[str, float | str | None]], Evaluation]
    doc: str

    def key(self, name: str) -> Key | None:
        return next((k for k in self.keys if k.name == name), None)


_REGISTRY: dict[str, Evaluator] = {}


def register(ev: Evaluator) -> None:
    """Make `ev` evaluable under its component type name and its built-in name."""
    for name in (ev.name, ev.builtin):
        if name in _REGISTRY and _REGISTRY[name] is not ev:
            raise ValueError(f"an evaluator `{name}` is already registered")
        _REGISTRY[name] = ev


def evaluator(name: str) -> Evaluator | None:
    _builtins()
    return _REGISTRY.get(name)


def evaluable() -> list[str]:
    """The component type names that have an evaluator."""
    _builtins()
    return sorted({ev.name for ev in _REGISTRY.values()})


_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")


def quantity_value(key: Key, raw: float | int | str) -> float:
    """The SI value of a number key from an SI float or a text `1500 rpm` (a unit is required for a
    key with a dimension, so that `n=1500` is not read as 1500 rad/s)."""
    assert key.unit is not None
    want_factor, want_dim, _ = parse_unit(key.unit)
    example = f"{key.name}=… {key.shown or key.unit}"
    if isinstance(raw, (int, float)) and not isinstance(raw, bool):
        value = float(raw)
    else:
        m = _NUMBER.match(str(raw))
        if m is None:
            raise EvaluationError(f"`{key.name}` = `{raw}` is not a number with a unit", key.name,
                                  f"write e.g. {example}")
        number, unit = float(m.group(1)), m.group(2)
        if not unit:
            if not want_dim.is_dimensionless:
                raise EvaluationError(f"`{key.name}` = {m.group(1)} has no unit", key.name,
                                      f"give the unit, e.g. {key.name}={m.group(1)} {key.shown or key.unit}")
            value = number
        else:
            try:
                factor, dim, offset = parse_unit(unit)
            except UnitError as exc:
                raise EvaluationError(f"`{key.name}`: {exc}", key.name, f"write e.g. {example}") from None
            if dim != want_dim or offset:
                raise EvaluationError(f"`{key.name}` is in `{unit}` ({dim}); it needs a unit of {want_dim}",
                                      key.name, f"write e.g. {example}")
            value = number * factor / want_factor
    if not math.isfinite(value) or value < 0:
        raise EvaluationError(f"`{key.name}` must be a finite value ≥ 0, got {value:g}", key.name)
    return value


def resolve_key(ev: Evaluator, name: str, raw: float | int | str) -> float | str:
    """One key's value: SI float for a number key, the text (one of its choices) for a text key."""
    from bgdsl.names import did_you_mean

    key = ev.key(name)
    if key is None:
        raise EvaluationError(f"`{name}` is not a key of {ev.name}", name,
                              did_you_mean(name, [k.name for k in ev.keys])
                              or f"the keys are {', '.join(k.name for k in ev.keys)}", code="ER030")
    if key.unit is not None:
        return quantity_value(key, raw)
    text = str(raw).strip().strip('"')
    if key.choices and text not in key.choices:
        raise EvaluationError(f"`{name}` = `{text}` is not one of {', '.join(key.choices)}", name,
                              did_you_mean(text, key.choices) or f"choose one of {', '.join(key.choices)}")
    if not text:
        raise EvaluationError(f"`{name}` is empty", name, f"give {key.doc}")
    return text


def resolve(ev: Evaluator, values: Mapping[str, float | int | str]) -> dict[str, float | str | None]:
    """Every key of `ev` from `values` (SI or text with unit) and the defaults."""
    given = {name: resolve_key(ev, name, raw) for name, raw in values.items()}
    out: dict[str, float | str | None] = {}
    for key in ev.keys:
        if key.name in given:
            out[key.name] = given[key.name]
        elif key.required:
            raise EvaluationError(f"{ev.name} needs `{key.name}` ({key.doc})", None,
                                  f"add {key.name}=… {key.shown or ''}".rstrip(), code="ER031")
        else:
            out[key.name] = key.default
    return out


def evaluate(name: str, **values: float | int | str) -> Evaluation:
    """Evaluate the loss law of component type or built-in `name` at the operating point `values`."""
    ev = evaluator(name)
    if ev is None:
        raise EvaluationError(f"`{name}` has no law that can be evaluated at a point", None,
                              f"evaluable: {', '.join(evaluable())}", code="ER032")
    return ev.law(resolve(ev, values))


# ---------------------------------------------------------------------------------- built-ins


def _power_parts(moment: float, omega: float) -> tuple[Part, ...]:
    return (Part("total", "M", moment, "N*m", "N*mm"),
            Part("power loss", "P", moment * omega, "W", "W"))


def _num(v: Mapping[str, float | str | None], key: str) -> float:
    return float(v[key])  # type: ignore[arg-type]  # a number key always resolves to a float


def _opt(v: Mapping[str, float | str | None], key: str) -> float | None:
    return None if v[key] is None else _num(v, key)


def _bearing(v: dict[str, float | str | None]) -> Evaluation:
    from bgdsl.library.bearing import BearingError, bearing_data, skf_moment

    omega = _num(v, "n")
    try:
        data = bearing_data(str(v["series"]))
        m = skf_moment(data, omega, _num(v, "Fr"), _num(v, "Fa"), _num(v, "nu"), lubrication=str(v["lubrication"]),
                       seal=str(v["seal"]), d_s=_opt(v, "d_s"), oil_level=_num(v, "oil_level"),
                       mu_bl=_num(v, "mu_bl"), mu_EHL=_opt(v, "mu_EHL"), K_Z=_opt(v, "K_Z"), K_rs=_opt(v, "K_rs"))
    except BearingError as exc:
        raise EvaluationError(str(exc), "series", exc.help, code="ER034") from None
    derived = (f" (not listed: the open {data.entry.base}'s row with {data.seal} seals)"
               if data.entry is not None and data.entry.derived else "")
    title = (f"Bearing {data.designation}: {data.kind_name}, series {data.series}, d × D × B = "
             f"{data.d:g} × {data.D:g} × {data.B:g} mm{derived}\n"
             f"SKF model at n = {omega * 60 / (2 * math.pi):.6g} rpm, "
             f"Fr = {_num(v, 'Fr'):.6g} N, Fa = {_num(v, 'Fa'):.6g} N, nu = {_num(v, 'nu') * 1e6:.6g} mm^2/s")
    parts = (Part("rolling", "M_rr", m.M_rr, "N*m", "N*mm"), Part("sliding", "M_sl", m.M_sl, "N*m", "N*mm"),
             Part("seals", "M_seal", m.M_seal, "N*m", "N*mm"), Part("drag", "M_drag", m.M_drag, "N*m", "N*mm"))
    return Evaluation(title, parts + _power_parts(m.total, omega))


def _lip(v: dict[str, float | str | None]) -> Evaluation:
    from bgdsl.library.seal import lip_seal_moment

    d, omega, count = _num(v, "d"), _num(v, "n"), _num(v, "count")
    if not 0 < d <= 2.0:
        raise EvaluationError(f"shaft diameter d = {d:g} m is not plausible for a lip seal", "d",
                              "give the diameter with its unit, e.g. d=30 mm")
    m = count * lip_seal_moment(d)
    title = (f"Seal (radial lip, ISO/TR 14179-2) on d = {d * 1e3:.6g} mm × {count:g} at "
             f"n = {omega * 60 / (2 * math.pi):.6g} rpm")
    return Evaluation(title, _power_parts(m, omega))


def _speed() -> Key:
    return Key("n", "rad/s", None, "shaft speed relative to the housing", "rpm", required=True)


@functools.cache
def _builtins() -> None:
    """Register the built-in evaluators once (lazily: the law modules import the compiler)."""
    from bgdsl.library.bearing import K_RS, MU_BL, SEAL_CHOICES

    register(Evaluator("Bearing", "bearing.skf", (
        Key("series", None, None, "designation: 6206, 61811-2RS1, 7208 BE, NU 210 ECP …", required=True),
        _speed(),
        Key("Fr", "N", 0.0, "radial load", "kN"),
        Key("Fa", "N", 0.0, "axial load", "kN"),
        Key("nu", "m^2/s", None, "operating viscosity of the lubricant", "mm^2/s", required=True),
        Key("lubrication", None, "grease", "sets K_rs", choices=tuple(K_RS)),
        Key("seal", None, "auto", "seal type (auto: from the designation's suffix)", choices=SEAL_CHOICES),
        Key("d_s", "m", None, "seal counterface diameter (default: from the catalogue)", "mm"),
        Key("oil_level", "m", 0.0, "oil bath level H (0: no bath, no drag)", "mm"),
        Key("mu_bl", "1", MU_BL, "boundary friction coefficient", "1"),
        Key("mu_EHL", "1", None, "full-film friction coefficient (default 0.05, 0.02 for rollers)", "1"),
        Key("K_Z", "1", None, "bearing-type geometry constant (default by type)", "1"),
        Key("K_rs", "1", None, "replenishment constant (default by lubrication)", "1"),
    ), _bearing, "SKF four-component frictional moment of a catalogue bearing"))
    register(Evaluator("Seal", "seal.lip", (
        Key("d", "m", None, "shaft diameter under the lip", "mm", required=True),
        _speed(),
        Key("count", "1", 1.0, "number of lip contacts on the shaft", "1"),
    ), _lip, "radial lip seal, ISO/TR 14179-2"))
