"""The primitive bond-graph elements: their ports, arguments and constitutive-law forms.

Contract: a table, nothing else. Sign conventions (power positive along the half-arrow):
  Se  e = E(t)                 Sf  f = F(t)            MSe/MSf/MR/MTF/MGY: modulus from signals
  R   e = r·f  | law e(f) | law f(e)
  C   e = q/c  | law e(q) | law q(e)      q' = f, state q (q0 = initial value)
  I   f = p/m  | law f(p) | law p(f)      p' = e, state p (p0 = initial value)
  TF  e1 = n·e2,  f2 = n·f1  (port 1 = the bond pointing in, port 2 = the bond pointing out)
  GY  e1 = r·f2,  e2 = r·f1
  0   common effort, flows sum to zero;  1  common flow, efforts sum to zero
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PrimitiveSpec:
    kind: str
    n_ports: int  # 0 for junctions (any number of bonds)
    linear: str | None  # name of the linear parameter (the positional argument)
    laws: tuple[tuple[str, str], ...] = ()  # (keyword, law variable): `e = expr(f)` → ("e", "f")
    initial: str | None = None  # `q0` / `p0`
    modulated: bool = False  # modulus may depend on signals
    time_varying: bool = False  # may depend on t
    doc: str = ""

    @property
    def keywords(self) -> tuple[str, ...]:
        names = [k for k, _ in self.laws]
        if self.initial:
            names.append(self.initial)
        if self.linear:
            names.append(self.linear)
        return tuple(names)


PRIMITIVES: dict[str, PrimitiveSpec] = {s.kind: s for s in (
    PrimitiveSpec("Se", 1, "e", time_varying=True, doc="effort source"),
    PrimitiveSpec("Sf", 1, "f", time_varying=True, doc="flow source"),
    PrimitiveSpec("MSe", 1, "e", modulated=True, time_varying=True, doc="modulated effort source"),
    PrimitiveSpec("MSf", 1, "f", modulated=True, time_varying=True, doc="modulated flow source"),
    PrimitiveSpec("R", 1, "r", laws=(("e", "f"), ("f", "e")), doc="resistor"),
    PrimitiveSpec("MR", 1, "r", modulated=True, time_varying=True, doc="modulated resistor"),
    PrimitiveSpec("C", 1, "c", laws=(("e", "q"), ("q", "e")), initial="q0", doc="compliance (capacitor)"),
    PrimitiveSpec("I", 1, "m", laws=(("f", "p"), ("p", "f")), initial="p0", doc="inertance (inertia)"),
    PrimitiveSpec("TF", 2, "n", doc="transformer"),
    PrimitiveSpec("GY", 2, "r", doc="gyrator"),
    PrimitiveSpec("MTF", 2, "n", modulated=True, time_varying=True, doc="modulated transformer"),
    PrimitiveSpec("MGY", 2, "r", modulated=True, time_varying=True, doc="modulated gyrator"),
    PrimitiveSpec("0", 0, None, doc="0-junction (common effort)"),
    PrimitiveSpec("1", 0, None, doc="1-junction (common flow)"),
)}

#: Variables that `X.v` may name on a primitive element (and on a junction).
ELEMENT_VARIABLES = {"e": "effort", "f": "flow", "p": "momentum (I only)", "q": "displacement (C only)"}
