"""Power terms of a compiled bond graph: what the energy ledger integrates.

Contract: `power_terms(system)` lists, for every element port that carries power, how to compute
the power flowing INTO the element (P = sign·e·f, sign +1 when the bond's half-arrow points at the
element) and the term's role:
  supply     sources (Se, Sf, MSe, MSf): supplied energy = −∫P dt
  dissipate  resistors (R, MR): dissipated energy = ∫P dt
  store      storage (C, I): Δstored = ∫P dt; for linear storage it is also ½q²/c, ½p²/m
  lossless   TF, GY, MTF, MGY ports: ∫(P1 + P2) dt = 0 exactly (power continuity)
  transfer   component ports: energy carried into the component through that port
Junctions hold no energy and carry no term. `integrate` says whether the ledger needs an energy
state for the term (linear storage gets its stored energy from its state analytically; lossless
two-ports need none); every term gets an activity state ∫|P| dt.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from bgdsl.energy.views import SystemView
    from bgdsl.ir.bondgraph import FlatBond

ROLE_OF_KIND = {"Se": "supply", "Sf": "supply", "MSe": "supply", "MSf": "supply", "R": "dissipate",
                "MR": "dissipate", "C": "store", "I": "store", "TF": "lossless", "GY": "lossless",
                "MTF": "lossless", "MGY": "lossless", "port": "transfer"}


@dataclass(frozen=True)
class PowerTerm:
    key: str  # "Rs", "g.1" (two-port port 1), "gear.a" (component port)
    element: str
    role: str
    e: str  # effort variable
    f: str  # flow variable
    sign: float
    owner: str | None
    integrate: bool


def power_terms(system: SystemView) -> list[PowerTerm]:
    g = system.graph
    ends = g.bonds_of()
    out: list[PowerTerm] = []
    b: FlatBond | None  # the bond of the term (None: a two-port side without one)
    for name, el in g.elements.items():
        role = el.role or ROLE_OF_KIND.get(el.kind)
        if role is None:
            continue
        bonds = ends[name]
        if el.kind == "port":
            owner = el.owner or ""
            outer = [b for b in bonds if not (b.dst if b.src == name else b.src).startswith(owner + ".")]
            if outer:
                b = outer[0]
                out.append(PowerTerm(name, name, role, f"e{b.index}", f"f{b.index}",
                                     1.0 if b.dst == name else -1.0, el.owner, True))
            continue
        if role == "lossless":
            for i, b in ((1, next((b for b in bonds if b.dst == name), None)),
                         (2, next((b for b in bonds if b.src == name), None))):
                if b is not None:
                    out.append(PowerTerm(f"{name}.{i}", name, role, f"e{b.index}", f"f{b.index}",
                                         1.0 if i == 1 else -1.0, el.owner, False))
            continue
        if not bonds:
            continue
        b = bonds[0]
        # a dependent storage has no state to read its energy from: its ∫P dt is integrated
        linear_storage = (el.kind in ("C", "I") and role == "store" and el.law is None
                          and name not in system.causal.derivative)
        out.append(PowerTerm(name, name, role, f"e{b.index}", f"f{b.index}", 1.0 if b.dst == name else -1.0,
                             el.owner, not linear_storage))
    return out
