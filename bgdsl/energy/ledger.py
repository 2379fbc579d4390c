"""The energy ledger: who supplied, stored and dissipated how much, and does the balance close.

Contract: `build_ledger(compiled, ode, table)` turns a finished run into a `Ledger`, from stored
results only (no re-simulation):
  exact ledger (default): energies are states of the ODE, integrated with the model (∫P dt for
    every non-trivial term, ∫|P| dt for the activity); linear storage uses ½q²/c and ½p²/m;
  postprocess ledger (`ledger = postprocess`): E ≈ Σ P(t_i)·Δt_i over the output grid (the seed
    paper's eq. 5, left rectangle rule), activity Σ |P(t_i)|·Δt_i; storage still analytic
    (linear) or from the same sum (nonlinear) — cheaper, but the balance drifts with Δt.
Per element: supplied (sources: −∫P), stored (Δ over the run), dissipated (R, MR), transferred
(component ports: into the component), activity (∫|P|). Balance, globally and per component:
  supplied = Δstored + dissipated + residual
where, for a component, supplied includes what entered through its ports. Relative residual =
|residual| / max(|supplied|, |Δstored| + |dissipated|, ½·throughput, tiny), throughput = Σ ∫|P| dt
of the sources, resistors and storages (and, for a component, its ports): the normaliser of Powertrain
Blockset's energy-balance check. Without it a lossless free oscillator (supplied = Δstored =
dissipated ≈ 0) would show a relative residual of 1 from round-off alone.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from bgdsl.energy.terms import PowerTerm, power_terms
from bgdsl.ir import bondgraph as bg

TINY = 1e-300
#: Terms whose ∫|P| dt make up the throughput that normalises the balance (not the lossless two-ports,
#: which pass power on; a component adds its ports).
THROUGHPUT_ROLES = ("supply", "dissipate", "store")
MODEL_CATEGORIES = {"supply": "sources", "store": "storage", "dissipate": "losses", "lossless": "transmission"}


@dataclass(frozen=True)
class ElementEnergy:
    element: str
    kind: str
    role: str
    component: str  # innermost owning instance ("" at model level)
    category: str
    supplied_J: float = 0.0
    stored_J: float = 0.0
    dissipated_J: float = 0.0
    transferred_J: float = 0.0
    activity_J: float = 0.0
    mean_power_W: float = 0.0


@dataclass(frozen=True)
class Balance:
    supplied_J: float
    stored_J: float
    dissipated_J: float
    residual_J: float
    relative: float

    @staticmethod
    def of(supplied: float, stored: float, dissipated: float, throughput: float = 0.0) -> Balance:
        residual = supplied - stored - dissipated
        scale = max(abs(supplied), abs(stored) + abs(dissipated), 0.5 * throughput, TINY)
        return Balance(supplied, stored, dissipated, residual, abs(residual) / scale)


@dataclass(frozen=True)
class ComponentEnergy:
    name: str
    type_name: str
    category: str
    fidelity: str
    supplied_J: float  # internal sources + energy entering through its ports
    stored_J: float
    dissipated_J: float
    activity_J: float
    balance: Balance


@dataclass(frozen=True)
class Ledger:
    method: str  # "exact" | "postprocess"
    t_start: float
    t_end: float
    elements: tuple[ElementEnergy, ...]
    components: tuple[ComponentEnergy, ...]
    balance: Balance
    by_category: dict[str, float] = field(default_factory=dict)  # dissipated energy per category
    cosim: dict = field(default_factory=dict)  # per co-simulated bond E_model, E_unit, residual; per unit
    #: `via postprocess`: losses not applied during the run, integrated afterwards from the recorded
    #: speed and loads (trapezoidal rule on the output grid), element → J; not part of the balance
    postprocessed: dict[str, float] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        return self.t_end - self.t_start

    @property
    def mean_input_power_W(self) -> float:
        return self.balance.supplied_J / self.duration if self.duration > 0 else 0.0


def _stored_energy(el: bg.FlatElement, x: np.ndarray) -> np.ndarray:
    """½q²/c or ½p²/m for a linear storage element, from its state values."""
    param = el.value.value if isinstance(el.value, bg.FConst) else np.nan
    return 0.5 * x * x / param


def _category(graph: bg.BondGraph, owner: str | None, role: str) -> str:
    if owner and owner in graph.instances:
        return graph.instances[owner].category
    return MODEL_CATEGORIES.get(role, "other")


def build_ledger(compiled, ode, table, cosim: dict | None = None) -> Ledger:
    """`cosim`: `bgdsl.runner.cosim.cosim_energy` of a co-simulated run — each unit's stored energy
    joins the ledger as a row, and its bonds' coupling residuals are kept in `Ledger.cosim` (they
    are part of the balance residual: energy the coupling itself created or lost)."""
    graph = compiled.graph
    system = compiled.system
    terms = power_terms(system)
    exact = any(True for _ in compiled.code.module.LEDGER)
    t = np.asarray(ode.t)
    t0, t1 = float(t[0]), float(t[-1])
    state_row = {s.element: i for i, s in enumerate(system.states)}
    energy: dict[str, float] = {}
    activity: dict[str, float] = {}
    if exact:
        for index, kind, key in compiled.code.module.LEDGER:
            (energy if kind == "E" else activity)[key] = float(ode.y[index, -1] - ode.y[index, 0])
    else:
        dt = np.diff(t)
        for term in terms:
            p = term.sign * table[_col(term, "e")].to_numpy() * table[_col(term, "f")].to_numpy()
            energy[term.key] = float(np.sum(p[:-1] * dt))  # eq. 5: Σ P(t_i)·Δt_i
            activity[term.key] = float(np.sum(np.abs(p[:-1]) * dt))
    rows: list[ElementEnergy] = []
    per_element: dict[str, dict[str, float]] = defaultdict(lambda: defaultdict(float))
    for term in terms:
        acc = per_element[term.element]
        acc["activity"] += activity.get(term.key, 0.0)
        if term.role == "supply":
            acc["supplied"] += -energy[term.key]
        elif term.role == "dissipate":
            acc["dissipated"] += energy[term.key]
        elif term.role in ("transfer", "cosim"):  # cosim: into a co-simulated unit (3D solver)
            acc["transferred"] += energy[term.key]
        elif term.role == "store":
            el = graph.elements[term.element]
            if term.integrate:
                acc["stored"] += energy[term.key]
            else:
                x = ode.y[state_row[term.element]]
                e = _stored_energy(el, np.array([x[0], x[-1]]))
                acc["stored"] += float(e[1] - e[0])
    duration = max(t1 - t0, TINY)
    by_term_role = {}
    for term in terms:
        by_term_role.setdefault(term.element, term)
    for name, acc in per_element.items():
        term = by_term_role[name]
        el = graph.elements[name]
        owner = el.owner
        main = {"supply": acc["supplied"], "dissipate": acc["dissipated"], "store": acc["stored"],
                "transfer": acc["transferred"]}.get(term.role, 0.0)
        rows.append(ElementEnergy(name, el.kind, term.role, owner or "", _category(graph, owner, term.role),
                                  acc["supplied"], acc["stored"], acc["dissipated"], acc["transferred"],
                                  acc["activity"], main / duration))
    if cosim:  # each co-simulated bond's energy as the 1D side sees it: exactly its ledger term
        cosim = {**cosim, "bonds": dict(cosim.get("bonds", {}))}
        for name, spec in graph.cosim.items():
            for label, _e, _f, element, sign in spec.bonds:
                key = f"{name}.{label}"
                if key in cosim["bonds"] and element in energy:
                    b = dict(cosim["bonds"][key])
                    b["E_model_J"] = sign * energy[element]
                    b["residual_J"] = b["E_model_J"] - b["E_unit_J"]
                    b["direction"] = sign  # +1: the bond's energy goes into the unit, −1: out of it
                    cosim["bonds"][key] = b
    for unit, e in (cosim or {}).get("units", {}).items():  # a co-simulated instance's own energy
        instance = next((n for n, sp in graph.cosim.items() if n.replace(".", "_") == unit), unit)
        rows.append(ElementEnergy(f"{instance}.3D", "unit", "store", instance,
                                  _category(graph, instance, "store"), stored_J=e.get("stored", 0.0),
                                  activity_J=abs(e.get("drive_work", 0.0)),
                                  mean_power_W=e.get("stored", 0.0) / duration))
        # what the unit dissipates itself (its shaft end's damper, a flexible body's damping); the
        # joints' friction work is not: the 1D bearing models dissipate it and count it already
        damping = e.get("damping_work", 0.0)
        if damping:
            rows.append(ElementEnergy(f"{instance}.3D.damping", "unit", "dissipate", instance,
                                      _category(graph, instance, "dissipate"), dissipated_J=damping,
                                      mean_power_W=damping / duration))
    supplied = sum(r.supplied_J for r in rows)
    stored = sum(r.stored_J for r in rows)
    dissipated = sum(r.dissipated_J for r in rows)
    components = _components(graph, rows)
    cats: dict[str, float] = defaultdict(float)
    for r in rows:
        if r.dissipated_J:
            cats[r.category] += r.dissipated_J
    throughput = sum(r.activity_J for r in rows if r.role in THROUGHPUT_ROLES)
    post = {}
    for element, shadow in graph.postprocessed.items():
        if shadow in table and f"{element}.f" in table:
            p = table[shadow].to_numpy() * table[f"{element}.f"].to_numpy()
            post[element] = float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t)))
    return Ledger("exact" if exact else "postprocess", t0, t1, tuple(rows), tuple(components),
                  Balance.of(supplied, stored, dissipated, throughput), dict(cats), dict(cosim or {}), post)


def _col(term: PowerTerm, what: str) -> str:
    """The table column of a term's effort or flow (see bgdsl.runner.columns)."""
    if term.role == "lossless":
        element, port = term.key.rsplit(".", 1)
        return f"{element}.{what}{port}"
    return f"{term.element}.{what}"


def _components(graph: bg.BondGraph, rows: list[ElementEnergy]) -> list[ComponentEnergy]:
    """Each instance with everything inside it (nested instances included) and what crossed its ports."""
    out = []
    for name, inst in graph.instances.items():
        prefix = name + "."
        inside = [r for r in rows if r.element.startswith(prefix) and r.role != "transfer"]
        ports = [r for r in rows if r.role == "transfer" and r.component == name]
        ports_in = sum(r.transferred_J for r in ports)
        throughput = sum(r.activity_J for r in ports) + sum(r.activity_J for r in inside
                                                            if r.role in THROUGHPUT_ROLES)
        supplied = ports_in + sum(r.supplied_J for r in inside)
        stored = sum(r.stored_J for r in inside)
        dissipated = sum(r.dissipated_J for r in inside)
        activity = sum(r.activity_J for r in inside)
        out.append(ComponentEnergy(name, inst.type_name, inst.category, inst.fidelity, supplied, stored,
                                   dissipated, activity, Balance.of(supplied, stored, dissipated, throughput)))
    return out
