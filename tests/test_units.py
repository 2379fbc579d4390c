"""Tests for bgdsl.units: dimensions, quantities, unit parsing and bond-graph domains."""

from __future__ import annotations

import contextlib
import math
import os
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bgdsl import units as U
from bgdsl.units import (
    ANGULAR_VELOCITY,
    CURRENT,
    DIMENSIONLESS,
    DOMAINS,
    ENERGY,
    FORCE,
    LENGTH,
    MASS,
    POWER,
    PRESSURE,
    TEMPERATURE,
    TIME,
    TORQUE,
    VELOCITY,
    VOLTAGE,
    VOLUME_FLOW,
    Dim,
    DimensionError,
    Quantity,
    UnitError,
    element_param_dims,
    format_si,
    parse_unit,
    quantity,
)

EXACT = 1e-12  # relative tolerance for conversion factors that are exact by definition


def factor(text: str) -> float:
    return parse_unit(text)[0]


def dim(text: str) -> Dim:
    return parse_unit(text)[1]


# --------------------------------------------------------------------------------------------------
# Dim
# --------------------------------------------------------------------------------------------------


def test_dim_arithmetic() -> None:
    assert FORCE == MASS * LENGTH / TIME**2
    assert FORCE.exponents == (1, 1, -2, 0, 0, 0, 0)
    assert ENERGY / TIME == POWER
    assert (LENGTH**2) ** Fraction(1, 2) == LENGTH
    assert LENGTH**0.5 * LENGTH**0.5 == LENGTH
    assert (VELOCITY / VELOCITY).is_dimensionless
    assert DIMENSIONLESS.is_dimensionless and not LENGTH.is_dimensionless
    assert Dim(length=1, time=-1) == VELOCITY
    assert Dim(length=Fraction(2, 2)) == LENGTH  # normalised Fractions compare equal


def test_dim_is_frozen_and_hashable() -> None:
    assert len({FORCE, MASS * LENGTH / TIME**2, TORQUE, ENERGY}) == 2  # torque and energy coincide
    with pytest.raises(AttributeError):
        FORCE.length = Fraction(2)  # type: ignore[misc]


def test_dim_rejects_irrational_float_power() -> None:
    with pytest.raises(DimensionError):
        _ = LENGTH**0.3183


def test_dim_str_uses_named_units() -> None:
    assert str(FORCE) == "N"
    assert str(TORQUE) == "N*m"
    assert str(POWER) == "W"
    assert str(PRESSURE) == "Pa"
    assert str(VOLTAGE) == "V"
    assert str(CURRENT) == "A"
    assert str(VELOCITY) == "m/s"
    assert str(ANGULAR_VELOCITY) == "rad/s"
    assert str(FORCE / LENGTH) == "N/m"
    assert str(DIMENSIONLESS) == "1"


def test_dim_str_falls_back_to_base_units() -> None:
    assert str(FORCE / LENGTH**2 / TIME) == "kg/(m*s^3)"
    assert str(DIMENSIONLESS / (MASS * LENGTH**3)) == "1/(kg*m^3)"
    assert str(LENGTH ** Fraction(1, 2)) == "m^(1/2)"
    assert (MASS * LENGTH**2 / TIME**2).base_form() == "kg*m^2/s^2"


def test_named_dims_parse_back() -> None:
    # Every display name must be valid unit text for the same dimension, so messages can be pasted.
    for d, name in U._NAMED_DIM_LIST:
        assert dim(name) == d, name
    for d in (FORCE / LENGTH**2 / TIME, LENGTH ** Fraction(-1, 2), DIMENSIONLESS / (MASS * LENGTH**3)):
        assert dim(d.base_form()) == d


# --------------------------------------------------------------------------------------------------
# Quantity
# --------------------------------------------------------------------------------------------------


def test_quantity_arithmetic() -> None:
    f = Quantity(2.0, FORCE)
    v = Quantity(3.0, VELOCITY)
    assert f * v == Quantity(6.0, POWER)
    assert (f + f).value == 4.0 and (f - f).value == 0.0
    assert (f / v).dim == FORCE / VELOCITY
    assert -f == Quantity(-2.0, FORCE) and abs(-f) == f
    assert 2 * f == Quantity(4.0, FORCE) and f * 2 == 2 * f
    assert (1 / Quantity(4.0, TIME)) == Quantity(0.25, DIMENSIONLESS / TIME)
    assert Quantity(0.5) + 1 == Quantity(1.5)
    assert f < Quantity(3.0, FORCE) and f >= Quantity(2.0, FORCE)
    assert Quantity(0.1 + 0.2, LENGTH).isclose(Quantity(0.3, LENGTH))


def test_quantity_add_mismatch_is_readable() -> None:
    with pytest.raises(DimensionError, match=r"cannot add N and m/s"):
        _ = Quantity(1.0, FORCE) + Quantity(1.0, VELOCITY)
    with pytest.raises(DimensionError, match=r"cannot subtract"):
        _ = Quantity(1.0, FORCE) - 1.0
    with pytest.raises(DimensionError):
        _ = Quantity(1.0, FORCE) < Quantity(1.0, LENGTH)


def test_quantity_powers() -> None:
    area = Quantity(4.0, LENGTH**2)
    root = area**0.5
    assert root.dim == LENGTH and root.value == pytest.approx(2.0, rel=EXACT)
    assert (Quantity(8.0, LENGTH**3) ** Quantity(1 / 3)).dim == LENGTH
    assert (Quantity(2.0, LENGTH) ** 2).dim == LENGTH**2
    assert Quantity(2.0) ** 0.3183 == Quantity(2.0**0.3183)  # dimensionless base: any real power
    assert (2 ** Quantity(3.0)).value == 8.0
    with pytest.raises(DimensionError):
        _ = Quantity(2.0, LENGTH) ** 0.3183  # m^0.3183 is not a dimension
    with pytest.raises(DimensionError):
        _ = Quantity(2.0) ** Quantity(1.0, LENGTH)  # exponent must be dimensionless


def test_quantity_helper_and_format() -> None:
    assert quantity(100.0, "mm") == Quantity(pytest.approx(0.1, rel=EXACT), LENGTH)
    assert quantity(3.0, None) == Quantity(3.0, DIMENSIONLESS)
    assert quantity(20.0, "degC").value == pytest.approx(293.15, rel=EXACT)
    assert quantity(1.0, "kW").to("W") == pytest.approx(1000.0, rel=EXACT)
    assert quantity(293.15, "K").to("degC") == pytest.approx(20.0, rel=EXACT)
    assert format_si(0.1, LENGTH) == "0.1 m"
    assert format_si(100.0, FORCE / LENGTH) == "100 N/m"
    assert str(Quantity(0.5)) == "0.5"


# --------------------------------------------------------------------------------------------------
# parse_unit: known conversions
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "expected_factor", "expected_dim"),
    [
        ("rpm", 2 * math.pi / 60, ANGULAR_VELOCITY),
        ("mm^2/s", 1e-6, LENGTH**2 / TIME),
        ("kW", 1000.0, POWER),
        ("bar", 1e5, PRESSURE),
        ("N*s/m", 1.0, FORCE / VELOCITY),
        ("rad/(N*m)", 1.0, DIMENSIONLESS / TORQUE),
        ("kg*m^2", 1.0, MASS * LENGTH**2),
        ("Hz", 1.0, DIMENSIONLESS / TIME),
        ("deg", math.pi / 180, DIMENSIONLESS),
        ("1/s", 1.0, DIMENSIONLESS / TIME),
        ("s^-1", 1.0, DIMENSIONLESS / TIME),
        ("m**2", 1.0, LENGTH**2),
        ("m^(1/2)", 1.0, LENGTH ** Fraction(1, 2)),
        ("%", 0.01, DIMENSIONLESS),
        ("%/s", 0.01, DIMENSIONLESS / TIME),
        ("µm", 1e-6, LENGTH),  # micro sign
        ("μm", 1e-6, LENGTH),  # Greek mu
        ("um", 1e-6, LENGTH),
        ("kΩ", 1000.0, VOLTAGE / CURRENT),
        ("kg m", 1.0, MASS * LENGTH),  # juxtaposition multiplies, as in pint
        ("1", 1.0, DIMENSIONLESS),
        ("delta_degC", 1.0, TEMPERATURE),
        (" N ", 1.0, FORCE),
    ],
)
def test_known_conversions(text: str, expected_factor: float, expected_dim: Dim) -> None:
    f, d, offset = parse_unit(text)
    assert f == pytest.approx(expected_factor, rel=EXACT)
    assert d == expected_dim
    assert offset == 0.0


def test_rad_per_newton_metre_is_base_form() -> None:
    assert dim("rad/(N*m)") == DIMENSIONLESS / (FORCE * LENGTH) == TIME**2 / (MASS * LENGTH**2)
    assert dim("rad/(N*m)") == dim("s^2/(kg*m^2)")


def test_offset_units() -> None:
    f, d, offset = parse_unit("degC")
    assert (f, d) == (1.0, TEMPERATURE)
    assert offset == pytest.approx(273.15, rel=EXACT)
    f, d, offset = parse_unit("degF")
    assert f == pytest.approx(5 / 9, rel=EXACT) and d == TEMPERATURE
    assert 32 * f + offset == pytest.approx(273.15, rel=EXACT)


@pytest.mark.parametrize("text", ["degC/s", "W/degC", "degC^2", "kg*degF"])
def test_offset_compounds_rejected(text: str) -> None:
    with pytest.raises(UnitError) as info:
        parse_unit(text)
    assert info.value.hint is not None and "K" in info.value.hint and "delta_deg" in info.value.hint


# --------------------------------------------------------------------------------------------------
# parse_unit: errors
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("text", "suggestion"), [("kgg", "kg"), ("rmp", "rpm"), ("RPM", "rpm"),
                                                  ("m2", "m^2")])
def test_unknown_unit_did_you_mean(text: str, suggestion: str) -> None:
    with pytest.raises(UnitError) as info:
        parse_unit(text)
    assert info.value.message == f"unknown unit `{text}`"
    assert info.value.hint == f"did you mean `{suggestion}`?"


@pytest.mark.parametrize(
    "text",
    ["import os", "__class__", "1e999", "", "   ", "m^^2", "()", "m/", "2*m", "2 m", "m 2", "m-1",
     "m)", "(m", "m^", "m^x", "^2", "*m", "m//s", "m^13", "s^(1/0)", "1/2", "0.5*m", "x" * 300,
     "m;s", "m\ns", "N·m", "N.m", "__import__('os')", "eval(1)", "m**-1**2", "byte", "bit", "count",
     "pixel", "dB", "Nm", "Pas", "kdegC", "nan", "inf", "Ym^12*Ym^12", "xyz"],
)
def test_garbage_raises_only_unit_error(text: str) -> None:
    with pytest.raises(UnitError) as info:
        parse_unit(text)
    assert info.value.message


def test_non_si_message() -> None:
    with pytest.raises(UnitError, match=r"`byte` is not a physical SI unit"):
        parse_unit("byte")


def test_unit_error_str_includes_hint() -> None:
    err = UnitError("unknown unit `xyz`", hint="did you mean `xy`?")
    assert err.message == "unknown unit `xyz`" and err.hint == "did you mean `xy`?"
    assert "did you mean" in str(err)
    assert UnitError("bad").hint is None


_ALPHABET = "mskgNAWVParadegCbr%µu_*/^()-. 0123456789x"


@settings(max_examples=300, deadline=None, database=None)
@given(st.text(alphabet=_ALPHABET, max_size=12))
def test_fuzz_only_unit_error(text: str) -> None:
    try:
        f, d, offset = parse_unit(text)
    except UnitError:
        return
    assert isinstance(d, Dim)
    assert math.isfinite(f) and f > 0 and math.isfinite(offset)


# Printable ASCII plus look-alikes and control characters; an explicit alphabet avoids hypothesis
# building its full-Unicode table on a cold start (about 2 s).
_WIDE_ALPHABET = "".join(chr(c) for c in range(32, 127)) + "µμΩΩ°·×é∞\n\t\x00\u200b"


@settings(max_examples=150, deadline=None, database=None)
@given(st.text(alphabet=_WIDE_ALPHABET, max_size=10))
def test_fuzz_arbitrary_text_only_unit_error(text: str) -> None:
    with contextlib.suppress(UnitError):
        parse_unit(text)


# --------------------------------------------------------------------------------------------------
# Caching and laziness
# --------------------------------------------------------------------------------------------------


def test_cache_returns_identical_object() -> None:
    first = parse_unit("N*m/rad")
    before = parse_unit.cache_info().hits
    second = parse_unit("N*m/rad")
    assert second is first
    assert parse_unit.cache_info().hits == before + 1


def test_repeated_conversions_reuse_the_parsed_unit() -> None:
    """What kept 10,000 conversions cheap, checked without a clock: after the first conversion of a
    unit text, every further one is a cache hit (no new parse through pint)."""
    texts = ["N", "m/s", "kg", "N*s/m", "rpm", "mm", "bar", "N*m", "kW", "degC"]
    for t in texts:
        parse_unit(t)  # warm the registry and the cache
    before = parse_unit.cache_info()
    for i in range(10_000):
        quantity(1.0, texts[i % len(texts)])
    after = parse_unit.cache_info()
    assert after.misses == before.misses
    assert after.hits - before.hits >= 10_000


def test_import_does_not_build_registry() -> None:
    code = ("import sys, bgdsl.units as u; assert 'pint' not in sys.modules; "
            "assert u._registry.cache_info().currsize == 0")
    # A fresh interpreter (this one has pint loaded already) that finds the same bgdsl package.
    root = str(Path(U.__file__).resolve().parents[2])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    subprocess.run([sys.executable, "-c", code], check=True, env=env)


# --------------------------------------------------------------------------------------------------
# Bond-graph domains
# --------------------------------------------------------------------------------------------------


def test_domains_are_power_conjugate() -> None:
    assert set(DOMAINS) == {"rotational", "translational", "electrical", "hydraulic"}
    for name, (effort, flow) in DOMAINS.items():
        assert effort * flow == POWER, name
    assert DOMAINS["hydraulic"] == (PRESSURE, VOLUME_FLOW)


def test_element_param_dims() -> None:
    assert element_param_dims("C", *DOMAINS["translational"])["param"] == dim("m/N")
    rot_c = element_param_dims("C", *DOMAINS["rotational"])
    assert rot_c["param"] == dim("rad/(N*m)") == DIMENSIONLESS / (FORCE * LENGTH)
    assert rot_c["q0"] == dim("rad")
    assert element_param_dims("R", *DOMAINS["electrical"]) == {"param": dim("V/A")}
    assert element_param_dims("I", *DOMAINS["translational"]) == {"param": MASS, "p0": dim("N*s")}
    assert element_param_dims("I", *DOMAINS["rotational"])["param"] == dim("kg*m^2")
    assert element_param_dims("C", *DOMAINS["electrical"])["param"] == dim("F")
    assert element_param_dims("I", *DOMAINS["electrical"])["p0"] == dim("Wb")
    assert element_param_dims("Se", *DOMAINS["hydraulic"]) == {"param": PRESSURE}
    assert element_param_dims("Sf", *DOMAINS["hydraulic"]) == {"param": VOLUME_FLOW}
    assert element_param_dims("TF", *DOMAINS["rotational"]) == {}
    assert element_param_dims("GY", *DOMAINS["rotational"]) == {}


def test_messages_say_dimensionless_in_words(tmp_path) -> None:
    assert DIMENSIONLESS.in_words() == "dimensionless" and TIME.in_words() == "in s"
    from bgdsl.compiler.check import check_file

    path = tmp_path / "t.bg"
    path.write_text("model t\nM : I(1 kg)\nv : 1\nv -> M\nsimulate { t_end = 5 }\n")
    _program, diags = check_file(path)
    (d,) = [d for d in diags if d.code == "EU002"]
    assert d.message == "`t_end` should be a time, this is dimensionless" and d.span.line == 5
