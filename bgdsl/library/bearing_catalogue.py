"""The bearing catalogue: rows of bgdsl/library/data/bearings.csv, the SKF friction and seal
constants, and the parsing of designations.

Contract:
- `catalogue()` is the packaged table, read and validated once; `load_catalogue(path)` reads any
  file of that format. A bad row raises `CatalogueError` naming `file:line` and the problem: a
  missing or non-positive number, D ≤ d, a shoulder diameter outside (d, D), a designation whose
  bore code or series disagrees with its row, a duplicate designation (also after
  normalisation), variants of one bearing with different d, D or B, an unknown series, an
  outside diameter that falls as the bore grows within a series.
- `lookup(designation)` returns the `Entry` of a deep groove ball bearing: an exact catalogue row
  (`6205-2RSH`, `61811-2RS1`, `6310 M`, the one-side form `6208-RSH`), or, for a seal or shield
  variant the table does not list, the open bearing's row with that seal (`derived` is True; its
  seal counterface is then looked up by `counterface`). Normalisation: case and spaces are
  ignored, and a suffix after `/` that starts with a letter (`/C3`, `/HC5`) is dropped (a `/`
  followed by a digit is part of the bore: `618/8`). An unknown designation raises
  `CatalogueError` with a did-you-mean from the catalogue in `help`.
- `dimension_row(base)` is the row whose d, D, B an angular contact or cylindrical roller bearing
  of the same ISO 15 dimension series borrows (`6208` for `7208 BE` and `NU 208`).
- `rs_constants(kind, series)` and `seal_rows(kind, seal)` read the two constant tables.
Nothing here computes a moment (bgdsl/library/bearing.py does).
"""

from __future__ import annotations

import csv
import functools
import math
import re
from dataclasses import dataclass
from pathlib import Path

DATA = Path(__file__).resolve().parent / "data"
CATALOGUE_FILE = DATA / "bearings.csv"
FRICTION_FILE = DATA / "skf_friction_constants.csv"
SEAL_FILE = DATA / "skf_seal_constants.csv"

#: Bearing type names of the constant tables, in the order of bgdsl.library.bearing's kind codes.
TYPES = ("deep_groove_ball", "angular_contact_ball", "cylindrical_roller")
#: Seal and shield suffixes of deep groove ball bearings (contact seals first).
SEAL_SUFFIXES = ("RS1", "RSH", "RSL", "RZ", "Z")


class CatalogueError(ValueError):
    """A designation the catalogue does not hold, or a bad catalogue row; `help` may suggest one."""

    def __init__(self, message: str, help: str | None = None):
        super().__init__(message)
        self.message, self.help = message, help


@dataclass(frozen=True)
class Entry:
    """One catalogue row (mm, kN as in the file) and the seal of its designation."""

    designation: str
    series: str
    d: float
    D: float
    B: float
    C: float
    C0: float
    d1: float | None
    d2: float | None
    base: str  # the open bearing's designation: 6205 for 6205-2RSH
    seal: str  # "none", "2RSH", "RSH", "2Z" …
    derived: bool = False  # a seal variant formed from the open bearing's row


def normalise(designation: str) -> str:
    """The lookup key of a designation: upper case, no spaces, no `/C3`-like suffix. The `-` before
    a seal suffix stays: without it `6222Z` could be 6222-Z or 622-2Z."""
    text = designation.upper().replace(" ", "")
    return re.sub(r"/[A-Z].*$", "", text)


_NAME = re.compile(r"^(?P<base>\d+(?:/\d+(?:\.\d+)?)?)(?:-(?P<seal>2?(?:RS1|RSH|RSL|RZ|Z)))?(?P<rest>[A-Z][A-Z0-9]*)?$")


def split(designation: str) -> tuple[str, str, str] | None:
    """(base, seal, other suffix) of a normalised deep groove ball designation, or None."""
    m = _NAME.match(normalise(designation))
    if m is None:
        return None
    return m.group("base"), m.group("seal") or "none", m.group("rest") or ""


def bore_of(base: str) -> tuple[str, float] | None:
    """(series, d [mm]) from a base designation: `6205` → (62, 25), `61811` → (618, 55),
    `618/8` → (618, 8), `623` → (62, 3) (a one-digit bore code is the bore itself)."""
    if "/" in base:
        series, bore = base.split("/", 1)
        return series, float(bore)
    if len(base) == 3:
        return base[:2], float(base[2])
    if len(base) not in (4, 5):
        return None
    series, code = (base[:2], base[2:]) if len(base) == 4 else (base[:3], base[3:])
    c = int(code)
    return series, float({0: 10, 1: 12, 2: 15, 3: 17}.get(c, 5 * c))


def _data_lines(path: Path) -> list[tuple[int, str]]:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise CatalogueError(f"{path}: cannot read the catalogue ({exc})") from None
    return [(i, ln) for i, ln in enumerate(text.splitlines(), start=1)
            if ln.strip() and not ln.lstrip().startswith("#")]


def _rows(path: Path, columns: tuple[str, ...]) -> list[tuple[int, dict[str, str]]]:
    lines = _data_lines(path)
    if not lines:
        raise CatalogueError(f"{path}: no header row")
    header_line, header = lines[0]
    names = [c.strip() for c in header.split(",")]
    if tuple(names) != columns:
        raise CatalogueError(f"{path}:{header_line}: the header must be `{','.join(columns)}`, "
                             f"it is `{header.strip()}`")
    out = []
    for line, raw in lines[1:]:
        cells = [c.strip() for c in next(csv.reader([raw]))]
        if len(cells) != len(names):
            raise CatalogueError(f"{path}:{line}: {len(cells)} cells for {len(names)} columns")
        out.append((line, dict(zip(names, cells))))
    return out


def _number(where: str, row: dict[str, str], key: str, required: bool = True,
            positive: bool = True) -> float | None:
    cell = row[key]
    if not cell:
        if required:
            raise CatalogueError(f"{where}: `{key}` is empty")
        return None
    try:
        value = float(cell)
    except ValueError:
        raise CatalogueError(f"{where}: `{key}` = `{cell}` is not a number") from None
    if not math.isfinite(value) or value < 0 or (positive and value == 0):
        raise CatalogueError(f"{where}: `{key}` = {cell} must be a finite number "
                             f"{'> 0' if positive else '≥ 0'}")
    return value


# ---------------------------------------------------------------------------------- constants

_RS_COLUMNS = ("type", "series", "R1", "R2", "R3", "R4", "S1", "S2", "S3", "S4", "S5")


@functools.cache
def _friction(path: Path = FRICTION_FILE) -> dict[tuple[str, str], tuple[float, ...]]:
    out: dict[tuple[str, str], tuple[float, ...]] = {}
    for line, row in _rows(path, _RS_COLUMNS):
        where = f"{path}:{line}"
        if row["type"] not in TYPES:
            raise CatalogueError(f"{where}: unknown bearing type `{row['type']}`; one of {', '.join(TYPES)}")
        key = (row["type"], row["series"])
        if key in out:
            raise CatalogueError(f"{where}: the constants of {key[0]} series {key[1]} are given twice")
        values = tuple(_number(where, row, k, required=False, positive=False) or 0.0 for k in _RS_COLUMNS[2:])
        if values[0] <= 0 or values[4] <= 0:
            raise CatalogueError(f"{where}: R1 and S1 must be > 0")
        out[key] = values
    return out


def rs_constants(kind: str, series: str) -> tuple[float, ...]:
    """(R1, R2, R3, R4, S1, S2, S3, S4, S5) of a bearing type and series (0 where not used)."""
    try:
        return _friction()[(kind, series)]
    except KeyError:
        raise CatalogueError(f"no SKF friction constants for {kind.replace('_', ' ')} series {series}") from None


def friction_series(kind: str) -> list[str]:
    """The series of a bearing type that have friction constants."""
    return [s for k, s in _friction() if k == kind]


@dataclass(frozen=True)
class SealRow:
    """One line of the SKF seal table: D_over < D ≤ D_incl [mm]."""

    D_over: float
    D_incl: float
    beta: float
    KS1: float
    KS2: float
    counterface: tuple[str, ...]  # catalogue columns of d_s, first given wins: d1, d2 or E


_SEAL_COLUMNS = ("seal", "type", "D_over", "D_incl", "beta", "KS1", "KS2", "counterface")


@functools.cache
def _seals(path: Path = SEAL_FILE) -> dict[tuple[str, str], tuple[SealRow, ...]]:
    out: dict[tuple[str, str], list[SealRow]] = {}
    for line, row in _rows(path, _SEAL_COLUMNS):
        where = f"{path}:{line}"
        if row["type"] not in TYPES:
            raise CatalogueError(f"{where}: unknown bearing type `{row['type']}`")
        lo = _number(where, row, "D_over", required=False, positive=False) or 0.0
        hi = _number(where, row, "D_incl", required=False)
        hi = math.inf if hi is None else hi
        vals = [_number(where, row, k, positive=False) for k in ("beta", "KS1", "KS2")]
        columns = tuple(row["counterface"].split())
        if not columns or any(c not in ("d1", "d2", "E") for c in columns):
            raise CatalogueError(f"{where}: counterface `{row['counterface']}` is not one or more of d1, d2, E")
        rows = out.setdefault((row["type"], row["seal"]), [])
        if not hi > lo or (rows and lo != rows[-1].D_incl):
            raise CatalogueError(f"{where}: the D ranges of {row['seal']} seals must follow each other "
                                 "without gap or overlap")
        rows.append(SealRow(lo, hi, vals[0], vals[1], vals[2], columns))  # type: ignore[arg-type]
    return {k: tuple(v) for k, v in out.items()}


def seal_rows(kind: str, seal: str) -> tuple[SealRow, ...] | None:
    """The seal table rows of a seal type (RS1, RSH, RSL, LS) on a bearing type, or None."""
    return _seals().get((kind, seal))


# ---------------------------------------------------------------------------------- catalogue

_COLUMNS = ("designation", "series", "d", "D", "B", "C", "C0", "d1", "d2", "one_side")


@dataclass(frozen=True)
class Catalogue:
    """The validated rows, by normalised designation (one-side forms point at their row)."""

    path: Path
    entries: dict[str, Entry]
    one_side: dict[str, str]  # normalised one-side designation → normalised two-side key
    bases: dict[str, list[str]]  # base → keys of its rows, in file order

    def designations(self) -> list[str]:
        names = [e.designation for e in self.entries.values()]
        names += [self.entries[k].designation.replace("-2", "-", 1) for k in self.one_side.values()]
        return names


def load_catalogue(path: str | Path) -> Catalogue:
    """Read and validate a bearing catalogue file (format: the header of bearings.csv)."""
    path = Path(path)
    entries: dict[str, Entry] = {}
    one_side: dict[str, str] = {}
    bases: dict[str, list[str]] = {}
    last_D: dict[str, tuple[float, float, int]] = {}  # series → (d, D, line) of the largest d so far
    known_series = set(friction_series(TYPES[0]))
    for line, row in _rows(path, _COLUMNS):
        where = f"{path}:{line}"
        name = row["designation"]
        parts = split(name)
        if not name or parts is None:
            raise CatalogueError(f"{where}: `{name}` is not a deep groove ball bearing designation")
        base, seal, _rest = parts
        if row["series"] not in known_series:
            raise CatalogueError(f"{where}: series `{row['series']}` has no friction constants "
                                 f"(known: {', '.join(sorted(known_series))})")
        d, D, B, C, C0 = (_number(where, row, k) for k in ("d", "D", "B", "C", "C0"))
        d1, d2 = (_number(where, row, k, required=False) for k in ("d1", "d2"))
        assert d is not None and D is not None and B is not None and C is not None and C0 is not None
        if not d < D:
            raise CatalogueError(f"{where}: D = {D:g} mm is not larger than d = {d:g} mm")
        for key, value in (("d1", d1), ("d2", d2)):
            if value is not None and not d < value < D:
                raise CatalogueError(f"{where}: {key} = {value:g} mm lies outside the ring (d = {d:g}, D = {D:g} mm)")
        bore = bore_of(base)
        if bore is None or bore[0] != row["series"] or bore[1] != d:
            raise CatalogueError(f"{where}: `{name}` reads as series {bore[0] if bore else '?'}, bore "
                                 f"{bore[1] if bore else '?'} mm; the row gives series {row['series']}, d = {d:g} mm")
        key = normalise(name)
        if key in entries or key in one_side:
            raise CatalogueError(f"{where}: `{name}` is listed twice")
        same = [entries[k] for k in bases.get(base, [])]
        if same and (same[0].d, same[0].D, same[0].B) != (d, D, B):
            raise CatalogueError(f"{where}: `{name}` has d × D × B = {d:g} × {D:g} × {B:g} mm, its variant "
                                 f"`{same[0].designation}` {same[0].d:g} × {same[0].D:g} × {same[0].B:g} mm")
        prev = last_D.get(row["series"])
        if prev is not None and d > prev[0] and prev[1] > D:
            raise CatalogueError(f"{where}: D = {D:g} mm is smaller than the {prev[1]:g} mm of the smaller "
                                 f"bore d = {prev[0]:g} mm (line {prev[2]}) in series {row['series']}")
        if prev is None or d >= prev[0]:
            last_D[row["series"]] = (d, D, line)
        entries[key] = Entry(name, row["series"], d, D, B, C, C0, d1, d2, base, seal)
        bases.setdefault(base, []).append(key)
        if row["one_side"]:
            single = normalise(row["one_side"])
            if not seal.startswith("2") or single != key.replace("-" + seal, "-" + seal[1:], 1) or single in entries:
                raise CatalogueError(f"{where}: one_side `{row['one_side']}` is not the one-side form of `{name}`")
            one_side[single] = key
    return Catalogue(path, entries, one_side, bases)


@functools.cache
def catalogue() -> Catalogue:
    """The packaged catalogue (read once)."""
    return load_catalogue(CATALOGUE_FILE)


def _open_row(cat: Catalogue, base: str) -> Entry | None:
    keys = cat.bases.get(base, [])
    open_rows = [cat.entries[k] for k in keys if cat.entries[k].seal == "none"]
    return open_rows[0] if open_rows else None


def suggest(designation: str, cat: Catalogue | None = None) -> str | None:
    """A did-you-mean hint from the catalogue's designations, or None."""
    import difflib

    cat = cat or catalogue()
    names = cat.designations()
    by_key = {normalise(n): n for n in names}
    hits = difflib.get_close_matches(normalise(designation), list(by_key), n=3, cutoff=0.6)
    return ("did you mean " + " or ".join(f"`{by_key[h]}`" for h in hits) + "?") if hits else None


def lookup(designation: str, cat: Catalogue | None = None) -> Entry:
    """The catalogue entry of a deep groove ball bearing designation (see the module contract)."""
    cat = cat or catalogue()
    key = normalise(designation)
    row: Entry | None  # a listed row, then the open bearing's row or None
    if key in cat.entries:
        return cat.entries[key]
    if key in cat.one_side:
        row = cat.entries[cat.one_side[key]]
        return Entry(designation, row.series, row.d, row.D, row.B, row.C, row.C0, row.d1, row.d2,
                     row.base, row.seal[1:])
    parts = split(designation)
    if parts is not None and parts[1] != "none" and not parts[2]:
        row = _open_row(cat, parts[0])
        if row is not None:
            return Entry(designation, row.series, row.d, row.D, row.B, row.C, row.C0, row.d1, None,
                         row.base, parts[1], derived=True)
    raise CatalogueError(f"no catalogue data for `{designation}`", suggest(designation, cat))


def counterface(entry: Entry, seal_kind: str, columns: tuple[str, ...], cat: Catalogue | None = None) -> float | None:
    """The seal counterface diameter [mm] of a bearing with `seal_kind` seals: the first of
    `columns` (d1, d2; the seal table's order) that the entry gives for its own seal, else that
    of a listed variant of the same bearing with that seal, else for d1 the open bearing's
    inner-ring shoulder; None when the catalogue has none."""
    if entry.seal.lstrip("2") == seal_kind:
        for column in columns:
            if getattr(entry, column, None) is not None:
                return getattr(entry, column)
    cat = cat or catalogue()
    row: Entry | None  # a listed variant, then the open bearing's row or None
    for column in columns:
        for key in cat.bases.get(entry.base, []):
            row = cat.entries[key]
            if row.seal.lstrip("2") == seal_kind and getattr(row, column) is not None:
                return getattr(row, column)
    if "d1" in columns:  # an RS1 lip runs on the inner-ring shoulder: that of the open bearing
        row = _open_row(cat, entry.base)
        return row.d1 if row is not None else None
    return None


def dimension_row(base: str, designation: str) -> Entry:
    """The row of `base` (`6208`) whose d, D, B another bearing type of the same dimension series
    borrows; CatalogueError naming `designation` when the catalogue has no row of that bore."""
    cat = catalogue()
    row = _open_row(cat, base)
    if row is None:
        keys = cat.bases.get(base, [])
        row = cat.entries[keys[0]] if keys else None
    if row is None:
        raise CatalogueError(f"no catalogue data for `{designation}` (its dimensions come from the "
                             f"{base} row, which the catalogue does not have)")
    return row
