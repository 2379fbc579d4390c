"""Gross energy flows of a ledger: what each source delivered and absorbed, and what passes through
each component with two or more power ends (energy in, out, lost, efficiency).

Contract: pure functions of a `Ledger` (the whole run or a window), no time series needed:
  sources      per source element: delivered = ∫max(−P, 0) dt, absorbed = ∫max(P, 0) dt, from
               its net energy −∫P dt and its activity ∫|P| dt (delivered = (A + net)/2,
               absorbed = (A − net)/2: exact for both ledger methods, since each integrates P and
               |P| with the same rule);
  components   per instance with at least two power ends — its ports and the sources inside it
               (a motor with its converter: the grid source and the shaft) —: in = Σ of the
               energies that entered (a port's transferred energy when > 0, an inner source's
               delivered energy), out = Σ of those that left, lost = its dissipation, stored =
               its Δstored, efficiency = out / in (None when nothing entered). The direction of
               a port is the sign of its energy over the run or window, so a gear driven
               backwards part of the time reports the net direction of each shaft.
`gross_input_J(ledger)` is Σ delivered over all sources: beside the net supplied energy, the
headline of a model in which a load is a source (absorbing) or the power flows both ways.
"""

from __future__ import annotations

from dataclasses import dataclass

from bgdsl.energy.ledger import ElementEnergy, Ledger


@dataclass(frozen=True)
class SourceFlow:
    element: str
    component: str
    category: str
    delivered_J: float
    absorbed_J: float
    net_J: float  # = delivered − absorbed (the ledger's supplied_J)


@dataclass(frozen=True)
class ComponentFlow:
    name: str
    type_name: str
    fidelity: str
    ends: int  # ports + inner sources
    in_J: float
    out_J: float
    lost_J: float
    stored_J: float
    efficiency: float | None


def _split(e: ElementEnergy) -> tuple[float, float]:
    """(delivered, absorbed) of a source; the two integrals round off independently, so a
    one-way source can show −1e-15 J absorbed: clipped at 0."""
    delivered = 0.5 * (e.activity_J + e.supplied_J)
    absorbed = 0.5 * (e.activity_J - e.supplied_J)
    return max(delivered, 0.0), max(absorbed, 0.0)


def source_flows(ledger: Ledger) -> list[SourceFlow]:
    """Every source element, in ledger order."""
    out = []
    for e in ledger.elements:
        if e.role == "supply":
            delivered, absorbed = _split(e)
            out.append(SourceFlow(e.element, e.component, e.category, delivered, absorbed, e.supplied_J))
    return out


def gross_input_J(ledger: Ledger) -> float:
    return sum(s.delivered_J for s in source_flows(ledger))


def component_flows(ledger: Ledger, min_ends: int = 2) -> list[ComponentFlow]:
    """Every instance with at least `min_ends` power ends (two: the two-port components), largest
    energy in first."""
    out = []
    for c in ledger.components:
        prefix = c.name + "."
        ports = [e for e in ledger.elements if e.role == "transfer" and e.component == c.name]
        inner = [e for e in ledger.elements if e.role == "supply" and e.element.startswith(prefix)]
        if len(ports) + len(inner) < min_ends:
            continue
        e_in = sum(max(p.transferred_J, 0.0) for p in ports)
        e_out = sum(max(-p.transferred_J, 0.0) for p in ports)
        for s in inner:
            delivered, absorbed = _split(s)
            e_in += delivered
            e_out += absorbed
        out.append(ComponentFlow(c.name, c.type_name, c.fidelity, len(ports) + len(inner), e_in, e_out,
                                 c.dissipated_J, c.stored_J, e_out / e_in if e_in > 0 else None))
    return sorted(out, key=lambda f: (-f.in_J, f.name))
