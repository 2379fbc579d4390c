"""The bearing catalogue (bgdsl/library/bearing_catalogue.py, bgdsl/library/data/bearings.csv):
coverage, rows against the SKF catalogue, designations with seal/shield suffixes, did-you-mean,
and the validation of a catalogue file (each problem reported at file:line).

Published values: the SKF product tables (catalogue 17000 EN, deep groove ball bearings) give
d, D, B in mm and C, C0 in kN to the digits typed below; the file must hold them exactly, so the
comparisons are exact. The seal moments are the SKF seal formula M = K_S1·d_s^β + K_S2 evaluated
here with the constants of SKF's seal table typed in (0.018, 2.25, 20 for RS1 seals with
62 < D ≤ 80 mm; 0.028, 2.25, 2 for RSH seals with D ≤ 52 mm), to rounding (1e-12 relative).
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from bgdsl.library.bearing import BearingError, bearing_data, seal_moment, skf_moment
from bgdsl.library.bearing_catalogue import CatalogueError, catalogue, load_catalogue, lookup, normalise

RPM = 2 * 3.141592653589793 / 60


def test_every_series_of_the_issue_covers_its_bores_up_to_100_mm():
    cat = catalogue()
    bores: dict[str, set[float]] = {}
    for e in cat.entries.values():
        bores.setdefault(e.series, set()).add(e.d)
    for series in ("60", "618", "619", "160", "62", "63"):
        assert {20.0, 50.0, 100.0} <= bores[series], series
    assert max(bores["64"]) == 90  # the public source lists series 64 up to d = 90 mm
    assert len(cat.entries) > 700


@pytest.mark.parametrize("designation, d, D, B, C, C0", [
    ("6010", 50, 80, 16, 22.9, 16), ("61910", 50, 72, 12, 14.6, 11.8), ("16010", 50, 80, 10, 16.8, 11.4),
    ("6410", 50, 130, 31, 87.1, 52), ("61811-2RS1", 55, 72, 9, 9.04, 8.8), ("6205", 25, 52, 15, 14.8, 7.8),
])
def test_rows_hold_the_published_catalogue_values(designation, d, D, B, C, C0):
    e = lookup(designation)
    assert (e.d, e.D, e.B, e.C, e.C0) == (d, D, B, C, C0)
    data = bearing_data(designation)
    assert (data.C, data.C0) == (C * 1e3, C0 * 1e3)  # kN in the file, N in the model


def test_sealed_thin_section_bearing_of_the_issue():
    # 61811-2RS1: D = 72 mm (RS1 row 62 < D ≤ 80), counterface d1 = 60.3 mm from its own row
    data = bearing_data("61811-2RS1")
    assert (data.series, data.seal) == ("618", "2RS1")
    assert seal_moment(data) == pytest.approx(0.018 * 60.3**2.25 + 20, rel=1e-12)
    m = skf_moment("61811-2RS1", 600 * RPM, 1000.0, 0.0, 68e-6)
    assert m.M_seal * 1e3 == pytest.approx(0.018 * 60.3**2.25 + 20, rel=1e-12)
    assert m.M_rr > 0 and m.M_sl > 0


def test_seal_and_shield_variants():
    # a row merged from two source lines: d2 = 18.6 mm for the RSH seal (D = 35 ≤ 52)
    assert seal_moment(bearing_data("6202-2RSH")) == pytest.approx(0.028 * 18.6**2.25 + 2, rel=1e-12)
    # the one-side form listed with its row: half the moment
    assert seal_moment(bearing_data("6202-RSH")) == pytest.approx(0.5 * (0.028 * 18.6**2.25 + 2), rel=1e-12)
    # shields and non-contact seals: no friction, in every series
    for name in ("16002-Z", "16002-2Z", "6222-Z", "61811-2RZ", "6010-2Z"):
        assert bearing_data(name).seal.lstrip("2") in ("Z", "RZ") and seal_moment(bearing_data(name)) == 0.0
    # a seal variant the catalogue does not list is formed from the open bearing (RS1: its d1)
    derived = lookup("6310-2RS1")
    assert derived.derived and derived.d1 == 68.7 and not lookup("6310").derived
    # cage variants are rows of their own
    assert lookup("6310 M").designation == "6310 M" and lookup("6310M").D == 110


def test_designation_normalisation():
    assert normalise("6205-2rsh /C3") == "6205-2RSH"
    assert normalise("618/8") == "618/8"  # a slash and a digit: part of the bore
    assert lookup("618/8").d == 8
    assert lookup("61811 - 2RS1").designation == "61811-2RS1"
    # ISO 15 dimension series shared with deep groove rows: NU 10xx ↔ 60xx, NU 22xx ↔ 622xx
    nu10 = bearing_data("NU 1010 ECP")
    assert (nu10.series, nu10.d, nu10.D, nu10.B) == ("10", 50, 80, 16)
    nu22 = bearing_data("NU 2208 ECP")
    assert (nu22.series, nu22.d, nu22.D, nu22.B) == ("22", 40, 80, 23)
    assert bearing_data("7208 BE").series == "72B" and bearing_data("7208 BE").D == 80


def test_unknown_designations_get_a_did_you_mean():
    with pytest.raises(CatalogueError) as err:
        lookup("61811-2RSX")
    assert "`61811-2RS1`" in (err.value.help or "")
    with pytest.raises(BearingError) as err2:
        bearing_data("6905")
    assert "`61905`" in (err2.value.help or "")
    # without the `-` a seal suffix is ambiguous (6222Z: 6222-Z or 622-2Z?): not guessed, suggested
    with pytest.raises(CatalogueError) as err3:
        lookup("62052RSH")
    assert "`6205-2RSH`" in (err3.value.help or "")


def test_unknown_designation_in_a_model_is_a_diagnostic_with_did_you_mean(tmp_path):
    from bgdsl.compiler.pipeline import compile_model
    from bgdsl.diagnostics import CompileError

    model = tmp_path / "m.bg"
    model.write_text(textwrap.dedent("""\
        model m
        J : I(0.01 kg*m^2)
        B : R(1e-3 N*m*s/rad)
        w : 1
        w -> J
        w -> B
        component Brg
          port shaft : rotational
          fidelity skf : bearing.skf(series = "61811-2RSX", nu = 20 mm^2/s)
        end
        b : Brg
        w -> b.shaft
        simulate { t_end = 1 s }
        """), encoding="utf-8")
    with pytest.raises(CompileError) as err:
        compile_model(model)
    diag = next(d for d in err.value.diagnostics if "61811-2RSX" in d.message)
    assert diag.code == "EU003" and diag.span is not None and diag.span.line == 9
    assert "`61811-2RS1`" in (diag.help or "")


# ---------------------------------------------------------------------------------- validation

HEADER = "# a test catalogue\ndesignation,series,d,D,B,C,C0,d1,d2,one_side\n"
GOOD = "6205,62,25,52,15,14.8,7.8,34.3,,\n6205-2RSH,62,25,52,15,14.8,7.8,,31.3,6205-RSH\n"


def test_a_valid_file_loads(tmp_path):
    path = tmp_path / "c.csv"
    path.write_text(HEADER + GOOD, encoding="utf-8")
    cat = load_catalogue(path)
    assert sorted(cat.designations()) == ["6205", "6205-2RSH", "6205-RSH"]


@pytest.mark.parametrize("row, message", [
    ("6206,62,30,30,16,20.3,11.2,,,", "D = 30 mm is not larger than d = 30 mm"),
    ("6206,62,30,62,16,-20.3,11.2,,,", "`C` = -20.3 must be a finite number > 0"),
    ("6206,62,30,62,16,20.3,,,,", "`C0` is empty"),
    ("6206,62,30,62,16,20.3,11.2,70,,", "d1 = 70 mm lies outside the ring"),
    ("6206,62,35,62,16,20.3,11.2,,,", "reads as series 62, bore 30.0 mm; the row gives series 62, d = 35 mm"),
    ("6206,69,30,62,16,20.3,11.2,,,", "series `69` has no friction constants"),
    ("6205,62,25,52,15,14.8,7.8,34.3,,", "`6205` is listed twice"),
    ("6205-2Z,62,25,55,15,14.8,7.8,,,", "its variant `6205` 25 × 52 × 15 mm"),
    ("6206,62,30,50,16,20.3,11.2,,,", "D = 50 mm is smaller than the 52 mm of the smaller bore"),
    ("6206-2Z,62,30,62,16,20.3,11.2,,,6207-Z", "is not the one-side form of `6206-2Z`"),
    ("6206,62,30,62,16,20.3,abc,,,", "`C0` = `abc` is not a number"),
    ("6206,62,30,62,16,20.3,11.2,,", "9 cells for 10 columns"),
])
def test_a_bad_row_is_reported_at_its_line(tmp_path, row, message):
    path = tmp_path / "c.csv"
    path.write_text(HEADER + GOOD + row + "\n", encoding="utf-8")
    with pytest.raises(CatalogueError) as err:
        load_catalogue(path)
    assert str(err.value).startswith(f"{path}:5: ")  # line 5: two header lines, two good rows
    assert message in str(err.value)


def test_a_wrong_header_is_reported(tmp_path):
    path = tmp_path / "c.csv"
    path.write_text("designation,d,D\n6205,25,52\n", encoding="utf-8")
    with pytest.raises(CatalogueError, match=r"c\.csv:1: the header must be"):
        load_catalogue(path)


def test_packaged_tables_name_their_public_source():
    data = Path(__file__).resolve().parents[1] / "bgdsl" / "library" / "data"
    for name in ("bearings.csv", "skf_friction_constants.csv", "skf_seal_constants.csv"):
        comments = [ln for ln in (data / name).read_text(encoding="utf-8").splitlines() if ln.startswith("#")]
        header = " ".join(comments)
        assert "SKF" in header and "JRaposo-m/SKF-Bearing-" in header, name


@pytest.mark.parametrize("series, R1, R2, S1, S2", [
    # SKF, "Geometry constants for rolling and sliding frictional moments", deep groove ball bearings
    ("60", 4.1e-7, 1.7, 3.73e-3, 14.6), ("618", 4.7e-7, 1.7, 6.50e-3, 0.78), ("619", 4.3e-7, 1.7, 4.75e-3, 3.6),
    ("160", 4.3e-7, 1.7, 4.63e-3, 4.25), ("62", 3.9e-7, 1.7, 3.23e-3, 36.5), ("63", 3.7e-7, 1.7, 2.84e-3, 92.8),
    ("64", 3.6e-7, 1.7, 2.43e-3, 198),
])
def test_friction_constants_are_skfs(series, R1, R2, S1, S2):
    from bgdsl.library.bearing_catalogue import rs_constants

    assert rs_constants("deep_groove_ball", series) == (R1, R2, 0, 0, S1, S2, 0, 0, 0)


def test_new_series_use_their_own_constants():
    # 61811 under a pure radial load: G_rr = R1·d_m^1.96·Fr^0.54 and G_sl = S1·d_m^-0.26·Fr^(5/3) with
    # the 618 constants (R1 = 4.7e-7, S1 = 6.50e-3), d_m = (55 + 72)/2 mm; to rounding
    m = skf_moment("61811", 600 * RPM, 1000.0, 0.0, 68e-6)
    dm = 0.5 * (55 + 72)
    assert m.G_rr == pytest.approx(4.7e-7 * dm**1.96 * 1000.0**0.54, rel=1e-12)
    assert m.G_sl == pytest.approx(6.50e-3 * dm**-0.26 * 1000.0 ** (5 / 3), rel=1e-12)
