"""FMUs in a model: `fmu.cs` / `fmu.me` (a component fidelity that runs an imported FMU as a
co-simulation unit) and `fmu.interface` (the boundary of a model exported as an FMU).

    component Rotor
      port shaft : rotational effort_in          # torque in, speed out
      output speed : rad/s
      fidelity fmu : fmu.cs(file = "rotor.fmu", shaft = "in: T, out: w", speed = "w")
    end

Each power port of the component is mapped by an argument named after it, `"in: A, out: B"`: A
is the FMU input that receives what the 1D side imposes on the port (the effort of an
`effort_in` port, the flow of a `flow_in` one), B the FMU output (or, model exchange, any Real
the FMU computes) that the 1D side receives back. A signal output of the component is mapped
to an FMU output by name (`speed = "w"`), a signal input to an FMU input. The ports need a fixed
causality: an FMU has inputs and outputs, not bonds. `file` is relative to the file of the
fidelity line. At `check` the mapping is compared with the FMU's modelDescription.xml: the file
(ER070), every port and signal mapped and the mapping well formed (ER071), each variable present,
Real, of the right causality (ER072), its unit of the port's effort or flow dimension (ER073,
when the FMU gives a unit), the port's causality fixed (ER074), the interface there (ER075).

On the 1D side the component is what a co-simulated mechanism is (bgdsl.library.mechanism): per
port a modulated source of what the unit sends back (MSf for `effort_in`, MSe for `flow_in`,
ledger role "cosim"), the imposed quantity sent to the unit; the run builds the unit with
solvers.fmu.unit.fmu_unit.

`fmu.interface(…)` has the same arguments without `file`: the component stands for the world
outside an exported FMU, so `bgdsl export` makes its mapped variables the FMU's inputs (what the
1D model receives) and outputs (what it imposes), and `bgdsl run` refuses the model (nobody is
on the other side).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import cast

from bgdsl.diagnostics import Diagnostic, Note, error
from bgdsl.ir.registry import Implementation, ParamSpec
from bgdsl.syntax import ast
from bgdsl.units import DOMAINS, Dim

_ITEM = re.compile(r"^\s*(in|out)\s*:\s*(\S(?:.*\S)?)\s*$")
#: CosimSpec kinds of the three implementations (bgdsl.runner.cosim builds the units of the first two)
KINDS = {"fmu.cs": "fmu.cs", "fmu.me": "fmu.me", "fmu.interface": "fmu.interface"}


def parse_port_map(text: str) -> tuple[str, str] | None:
    """`"in: A, out: B"` (either order) → (A, B); None when malformed."""
    found: dict[str, str] = {}
    for part in text.split(","):
        m = _ITEM.match(part)
        if m is None or m.group(1) in found:
            return None
        found[m.group(1)] = m.group(2)
    return (found["in"], found["out"]) if set(found) == {"in", "out"} else None


def unit_port_names(port: str, causality: str) -> tuple[str, str]:
    """The unit's (input, output) port names of a component port: what is sent, what comes back."""
    return (f"{port}_e", f"{port}_f") if causality == "effort_in" else (f"{port}_f", f"{port}_e")


def _string_arg(arg: ast.Arg) -> str | None:
    return arg.value.value if isinstance(arg.value, ast.String) else None


class FmuImplementation(Implementation):
    """An implementation whose ports and arguments are those of the component it is used in."""

    def check_interface(self, ctype, fid) -> list[Diagnostic]:
        out: list[Diagnostic] = []
        args: dict[str, ast.Arg] = {}
        for a in fid.impl.args:
            if a.name is None:
                out.append(error("ER007", f"arguments of `{self.name}` must be named", a.span))
            else:
                args[a.name] = a
        needs_file = self.name != "fmu.interface"
        known = {"file"} if needs_file else set()
        known |= set(ctype.ports) | set(ctype.outputs) | set(ctype.inputs)
        for name, a in args.items():
            if name not in known:
                from bgdsl.names import did_you_mean

                out.append(error("ER007", f"`{self.name}` in `{ctype.decl.name}` has no argument `{name}`",
                                 a.name_span or a.span,
                                 help=did_you_mean(name, known) or "its arguments are `file` and the component's "
                                                                   "ports and signals"))
        info = None
        if needs_file:
            info = self._describe(args.get("file"), fid, out)
        for name, port in ctype.ports.items():
            if port.causality is None:
                out.append(error("ER074", f"port `{name}` of `{ctype.decl.name}` needs a fixed causality to map "
                                          f"onto FMU variables", port.span,
                                 help=f"write `port {name} : {port.domain} effort_in` (the FMU receives the effort, "
                                      "returns the flow) or `flow_in`"))
                continue
            a = args.get(name)
            pair = parse_port_map(_string_arg(a) or "") if a is not None else None
            if pair is None:
                out.append(error("ER071", f"port `{name}` is not mapped to FMU variables" if a is None else
                                 f"the mapping of port `{name}` is not `\"in: VARIABLE, out: VARIABLE\"`",
                                 fid.impl.span if a is None else a.value.span,
                                 help=f'add `{name} = "in: <FMU input>, out: <FMU output>"`'))
                continue
            assert a is not None  # a mapping was parsed from it
            effort, flow = DOMAINS.get(port.domain, (None, None))
            sent, back = (effort, flow) if port.causality == "effort_in" else (flow, effort)
            if info is not None:
                self._variable(info, pair[0], ("input",), sent, f"the input of port `{name}`", a, out)
                self._variable(info, pair[1], self._readable(), back, f"the output of port `{name}`", a, out)
        for signals, causality, what in ((ctype.outputs, self._readable(), "output"),
                                         (ctype.inputs, ("input",), "input")):
            for name, decl in signals.items():
                a = args.get(name)
                var = _string_arg(a) if a is not None else None
                if var is None:
                    out.append(error("ER071", f"signal {what} `{name}` is not mapped to an FMU variable",
                                     fid.impl.span if a is None else a.value.span,
                                     notes=[Note("declared here", decl.span)],
                                     help=f'add `{name} = "<FMU {what}>"`'))
                    continue
                assert a is not None  # the variable was read from it
                if info is not None:
                    self._variable(info, var, causality, _signal_dim(decl), f"signal {what} `{name}`", a, out)
        if self.name == "fmu.interface":
            out += self._interface_names(ctype, args)
        return out

    def _readable(self) -> tuple[str, ...]:
        return ("output", "local") if self.name == "fmu.me" else ("output",)

    def _describe(self, arg: ast.Arg | None, fid, out: list[Diagnostic]):
        from bgdsl.ir.expand import source_dir
        from solvers.fmu.unit import FmuError, describe

        if arg is None or _string_arg(arg) is None:
            out.append(error("ER071" if arg is not None else "ER011",
                             f"`{self.name}` needs `file = \"NAME.fmu\"` (a string)",
                             fid.impl.span if arg is None else arg.value.span))
            return None
        path = source_dir(fid.impl.span) / cast(str, _string_arg(arg))  # a string: checked above
        if not path.is_file():
            out.append(error("ER070", f"FMU `{_string_arg(arg)}` not found (looked for {path})", arg.value.span,
                             help="the path is relative to the file of this fidelity line"))
            return None
        try:
            info = describe(str(path))
        except FmuError as exc:
            out.append(error("ER070", str(exc), arg.value.span))
            return None
        kind = "cs" if self.name == "fmu.cs" else "me"
        if kind not in info.kinds:
            other = "fmu.me" if kind == "cs" else "fmu.cs"
            which = "co-simulation" if kind == "cs" else "model-exchange"
            out.append(error("ER075", f"`{_string_arg(arg)}` has no {which} interface", fid.impl.span,
                             help=f"use `{other}`"))
            return None
        if kind == "me" and info.n_event_indicators:
            out.append(error("ER075", f"`{_string_arg(arg)}` has {info.n_event_indicators} event indicators: the "
                                      "model-exchange import does not locate events", fid.impl.span,
                             help="use `fmu.cs` (the FMU handles its own events)"))
            return None
        return info

    @staticmethod
    def _variable(info, var: str, causalities, dim: Dim | None, what: str, arg: ast.Arg, out) -> None:
        from solvers.fmu.unit import FmuError

        try:
            v = info.variable(var, causalities, what)
        except FmuError as exc:
            out.append(error("ER072", str(exc), arg.value.span))
            return
        have = info.unit_dims.get(v.unit) if v.unit else None
        if dim is not None and have is not None and have != tuple(dim.exponents):
            want = str(dim)
            out.append(error("ER073", f"`{var}` is in {v.unit}, but {what} is {dim.in_words()}", arg.value.span,
                             help=f"map a variable in {want} (or convert it inside the FMU)"))

    @staticmethod
    def _interface_names(ctype, args: Mapping[str, ast.Arg]) -> list[Diagnostic]:
        """An exported FMU's variable names must be unique."""
        seen: dict[str, str] = {}
        out = []
        for name, a in args.items():
            text = _string_arg(a) or ""
            pair = parse_port_map(text) if name in ctype.ports else None
            for var in (pair if pair else (text,)):
                if var in seen:
                    out.append(error("ER072", f"FMU variable `{var}` is mapped twice (`{seen[var]}` and `{name}`)",
                                     a.value.span))
                seen[var] = name
        return out


def _signal_dim(decl: ast.SignalDecl) -> Dim | None:
    if decl.unit is None:
        return None
    from bgdsl.units import UnitError, parse_unit

    try:
        return parse_unit(decl.unit.text)[1]
    except UnitError:
        return None  # reported by the unit check of the declaration itself


def _expand(kind: str):
    """The 1D side of an FMU unit (see the module docstring)."""
    interface = kind == "fmu.interface"

    def expand(ctx) -> None:
        inputs: list[tuple[str, str]] = []  # (unit input: what the 1D side sends, FMU variable)
        outputs: list[tuple[str, str]] = []  # (unit output: what the 1D side receives, FMU variable)
        sends: dict = {}
        bonds = []
        for port, (_domain, causality) in ctx.port_causality().items():
            fmu_in, fmu_out = parse_port_map(str(ctx.param(port))) or ("", "")
            assert fmu_in and causality is not None  # check_interface has ruled the rest out
            sent, back = unit_port_names(port, causality)
            # imported: the FMU's input takes what the 1D side sends; exported (the interface
            # stands for the world outside): the FMU's input is what the 1D side receives
            inputs.append((sent, fmu_out if interface else fmu_in))
            outputs.append((back, fmu_in if interface else fmu_out))
            # positive power: out of the component at effort_in ports, into it at flow_in ports
            # (as bgdsl.library.mechanism's joints and crank)
            if causality == "effort_in":  # the unit returns the flow: a flow source on the port
                ctx.element(f"src_{port}", "MSf", ctx.received(back), role="cosim")
                ctx.bond(f"src_{port}", port)
                sends[sent] = ctx.port_var(port, "e")
                bonds.append((port, sent, back, f"{ctx.name}.src_{port}", -1.0))
            else:  # the unit returns the effort: an effort source, power into it goes to the unit
                ctx.element(f"src_{port}", "MSe", ctx.received(back), role="cosim")
                ctx.bond(port, f"src_{port}")
                sends[sent] = ctx.port_var(port, "f")
                bonds.append((port, back, sent, f"{ctx.name}.src_{port}", 1.0))
        for name in ctx.outputs:
            outputs.append((name, str(ctx.param(name))))
            ctx.output(name, ctx.received(name))
        for name in ctx.inputs:
            inputs.append((name, str(ctx.param(name))))
            sends[name] = ctx.input(name)
        params: dict[str, object] = {"inputs": tuple(inputs), "outputs": tuple(outputs)}
        if not interface:
            path = ctx.component_dir / str(ctx.param("file"))  # as the check: the fidelity line's file
            if not path.is_file():
                raise ctx.fail(f"FMU `{ctx.param('file')}` not found (looked for {path})")
            params["file"] = str(path)
        ctx.cosim_unit(kind, params, sends, tuple(u for u, _ in outputs), tuple(bonds))
    return expand


_DOC = {"fmu.cs": "an imported FMI 2.0 co-simulation FMU (FMPy), co-simulated",
        "fmu.me": "an imported FMI 2.0 model-exchange FMU, integrated by solvers.ode, co-simulated",
        "fmu.interface": "the boundary of a model exported as an FMU: its mapped variables become the FMU's "
                         "inputs and outputs"}

IMPLEMENTATIONS = tuple(
    FmuImplementation(name, {}, params=((ParamSpec("file", "", "", "the FMU, relative to this file"),)
                                        if name != "fmu.interface" else ()),
                      doc=_DOC[name], expand=_expand(kind), power_terms=("cosim",))
    for name, kind in KINDS.items())
