"""Bearing data: the designations of the catalogue (bgdsl/library/bearing_catalogue.py) as
`BearingData` with the SKF model's constants, and the model-wide defaults (see the package docstring)."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from bgdsl.ir.registry import PortSpec
from bgdsl.library.bearing_catalogue import (
    TYPES,
    CatalogueError,
    Entry,
    catalogue,
    dimension_row,
    lookup,
    normalise,
    rs_constants,
)

ROT = PortSpec("rotational")
DATA = Path(__file__).resolve().parents[1] / "data"  # bgdsl/library/data

#: Regularisation speed ε of T = M·tanh(ω/ε) [rad/s] (≈ 1 r/min). The torque reaches 76 % of M at
#: ω = ε and 96 % at 2ε, so the steady SKF moment is reproduced above a few rad/s, far below loom
#: shaft speeds (main shaft ≈ 63 rad/s; oscillating shafts pass through zero in milliseconds).
#: Smaller ε is closer to Coulomb friction but stiffer: dT/dω at 0 is M/ε, which with a small
#: inertia J gives a time constant J·ε/M that the integrator must resolve.
EPS_SPEED = 0.1
#: Defaults of the SKF model (SKF 10000 EN, sliding frictional moment; μ_bl 0.12 as in SKF's later
#: stand-alone document "The SKF model for calculating the frictional moment"): boundary and
#: full-film friction coefficients.
MU_BL = 0.12
MU_EHL_MINERAL = 0.05
MU_EHL_CRB = 0.02
#: K_rs by lubrication method (SKF 10000 EN, replenishment/starvation reduction factor).
K_RS = {"oil-air": 6e-8, "grease": 6e-8, "oil-bath": 3e-8, "oil-jet": 3e-8}
#: rad/s → r/min
RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)

DGBB, ACBB, CRB = 0, 1, 2
KIND_NAMES = {DGBB: "deep groove ball", ACBB: "angular contact ball", CRB: "cylindrical roller"}

# K_Z, K_L (SKF: "Drag losses", table of geometric constants; public code JRaposo-m/SKF-Bearing-
# Selection-Tool, drag_loss_constants.csv)
_KZ = {DGBB: (3.1, 0.0), ACBB: (4.4, 0.0), CRB: (5.1, 0.65)}

_NON_CONTACT = ("Z", "RZ")
SEAL_CHOICES = ("auto", "none", "RSH", "2RSH", "RSL", "2RSL", "RS1", "2RS1", "LS", "2LS", "Z", "2Z", "RZ", "2RZ")


class BearingError(ValueError):
    """A bearing parameter the model cannot use (unknown designation, missing data …); `help` may
    hold a did-you-mean."""

    def __init__(self, message: str, help: str | None = None):
        super().__init__(message)
        self.help = help


# ---------------------------------------------------------------------------------- bearing data


@dataclass(frozen=True)
class BearingData:
    """One bearing: catalogue geometry in mm, C and C0 in N, SKF constants, and the seal of its suffix."""

    designation: str
    kind: int  # DGBB | ACBB | CRB
    series: str  # key of the R/S constants: "62", "618", "72B", "2" …
    d: float
    D: float
    B: float
    C: float  # N (0 when the public catalogue has no rating: angular contact, cylindrical roller)
    C0: float  # N (0 likewise: only deep groove ball bearings need it)
    entry: Entry | None  # the catalogue row (deep groove ball), for the seal counterface
    seal: str  # from the suffix: "none", "RSH", "2RSH", "Z" …

    @property
    def dm(self) -> float:
        return 0.5 * (self.d + self.D)

    @property
    def kind_name(self) -> str:
        return KIND_NAMES[self.kind]


def _rs(data: BearingData) -> tuple[float, float, float, float, float, float]:
    """R1, R2, R3, S1, S2, S3 of the bearing's series (R4, S4, S5 do not occur for these types)."""
    r1, r2, r3, _r4, s1, s2, s3, _s4, _s5 = rs_constants(TYPES[data.kind], data.series)
    return r1, r2, r3, s1, s2, s3


_ACBB_RE = re.compile(r"^(7[23])(\d\d)(BE|B|AC)[A-Z]*$")
# NU 2xx/3xx/10xx/22xx: a two-digit bore code after the dimension series (NU 2206 is series 22)
_CRB_RE = re.compile(r"^(NUP|NU|NJ|N)(10|22|2|3)(\d\d)([A-Z][A-Z0-9]*)?$")
# the deep groove series whose rows give the boundary dimensions (ISO 15 dimension series)
_SAME_DIMENSIONS = {"72": "62", "73": "63", "2": "62", "3": "63", "10": "60", "22": "622"}


def designations() -> list[str]:
    """The deep groove ball designations of the catalogue; 72xx B / NU 2xx … follow from them."""
    return sorted(catalogue().designations())


def bearing_data(designation: str) -> BearingData:
    """Parse a designation: `6205`, `61811-2RS1`, `6208-RSH`, `6310 M`, `7206 BECBP`, `7306 ACCBM`,
    `NU 206 ECP`, `NU 2208`. A suffix after `/` that starts with a letter (`6205/C3`) is ignored.
    Raises BearingError (with a did-you-mean in `help`) for a designation the catalogue lacks."""
    text = normalise(designation)
    m = _ACBB_RE.match(text)
    if m:
        series, bore, angle = m.groups()
        row = _dimension_row(_SAME_DIMENSIONS[series] + bore, designation)
        key = series + ("AC" if angle == "AC" else "B")
        return BearingData(designation, ACBB, key, row.d, row.D, row.B, 0.0, 0.0, None, "none")
    m = _CRB_RE.match(text)
    if m:
        _prefix, series, bore, _ec = m.groups()
        row = _dimension_row(_SAME_DIMENSIONS[series] + bore, designation)
        return BearingData(designation, CRB, series, row.d, row.D, row.B, 0.0, 0.0, None, "none")
    try:
        entry = lookup(designation)
    except CatalogueError as exc:
        raise BearingError(f"unknown bearing designation `{designation}`: not in the catalogue of deep groove "
                           "ball bearings (60, 618, 619, 160, 62, 63, 64 … with -2Z, -2RS1, -2RSH, -2RSL "
                           "suffixes), nor angular contact ball 72xx/73xx B or AC, nor cylindrical roller "
                           "NU 2xx/3xx/10xx/22xx", exc.help) from None
    return BearingData(designation, DGBB, entry.series, entry.d, entry.D, entry.B, entry.C * 1e3,
                       entry.C0 * 1e3, entry, entry.seal)


def _dimension_row(base: str, designation: str) -> Entry:
    try:
        return dimension_row(base, designation)
    except CatalogueError as exc:
        raise BearingError(exc.message) from None


# ---------------------------------------------------------------------------------- seals, drag
