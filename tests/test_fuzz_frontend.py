"""Robustness of the front end under generated and mutated input (hypothesis).

Two sources of input:
  (a) grammar-driven generation: .bg text built from the language's constructs (headers, params
      with units, elements, junctions, bonds with strokes, components with ports and fidelities,
      variants, simulate blocks) with random names, numbers and units — sometimes wrong, and
      sometimes corrupted further with the mutations of (b);
  (b) random mutations of the example models: delete, duplicate or swap lines, truncate, insert a
      character or a token of the grammar (each terminal's own regex generates it), flip a bit of
      a byte, insert random unicode.
The property, for every input: `check_file` does not raise; every diagnostic (and note) has a span
inside the file it names, with a sane line and column. The slowest input is reported (not asserted:
a wall-clock bound depends on the machine and its load; benchmarks/frontend.py measures speed).

Short mode (default): a few hundred inputs, well under a minute. Thorough mode, with
`BGDSL_FUZZ=thorough` (the tests are then marked slow, so run them with `-m slow`): ≥ 10,000 inputs.
Hypothesis prints the failing input; the example database is off and there is no deadline.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bgdsl.compiler.check import check_file
from bgdsl.compiler.expr import FUNCTIONS
from bgdsl.compiler.primitives import PRIMITIVES
from bgdsl.compiler.variants import COSIM_KEYS, SIMULATE_KEYS, VIA_KINDS
from bgdsl.diagnostics import Diagnostic
from bgdsl.source import Span
from bgdsl.syntax.builder import KEYWORDS
from bgdsl.syntax.parser import lark_parser
from bgdsl.units import DOMAINS

THOROUGH = os.environ.get("BGDSL_FUZZ") == "thorough"
#: Inputs per test: 2 tests × 150 = 300 in short mode, 2 × 6000 = 12,000 in thorough mode.
EXAMPLES_PER_TEST = 6000 if THOROUGH else 150

pytestmark = [pytest.mark.slow] if THOROUGH else []

REPO = Path(__file__).resolve().parents[1]
EXAMPLE_MODELS = {p.name: p.read_bytes() for p in sorted((REPO / "models" / "examples").glob("*.bg"))}

FUZZ_SETTINGS = settings(
    max_examples=EXAMPLES_PER_TEST,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much,
                           HealthCheck.large_base_example],
)


# ---------------------------------------------------------------- the property


@dataclass
class Stats:
    """What one fuzz test saw: inputs checked, the slowest and how long it took."""

    name: str
    count: int = 0
    slowest_s: float = 0.0
    slowest_input: bytes = b""
    codes: dict[str, int] = field(default_factory=dict)

    def report(self) -> str:
        top = ", ".join(f"{c}×{n}" for c, n in sorted(self.codes.items(), key=lambda kv: -kv[1])[:8])
        return (f"{self.name}: {self.count} inputs, slowest {self.slowest_s * 1000:.1f} ms "
                f"({len(self.slowest_input)} bytes); most frequent codes: {top}\n"
                f"  slowest input: {self.slowest_input[:400]!r}")


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder for the fuzzed file, with a library it may import (and a model it must not); the
    examples import the standard library by name."""
    d = tmp_path_factory.mktemp("fuzz") / "examples"
    d.mkdir()
    (d / "lib.bg").write_text("library lib\nparam k_lib = 10 N/m\ncomponent Spring(k = 1 N/m)\n"
                              "  port a : translational\n  fidelity lin {\n    K : C(1/k)\n    a -> K\n"
                              "  }\nend\n", encoding="utf-8")
    (d / "other_model.bg").write_text("model other\n", encoding="utf-8")
    # One-time set-up (the parser's tables, the unit registry) happens outside the timed inputs.
    lark_parser()
    check_file(REPO / "models" / "examples" / "drivetrain.bg")
    return d


def _spans(diag: Diagnostic) -> list[Span]:
    return [s for s in (diag.span, *(n.span for n in diag.notes)) if s is not None]


def check_input(data: bytes, workdir: Path, stats: Stats, variant: str | None = None) -> None:
    """Write `data` as a model file, check it, and assert the property."""
    path = workdir / "fuzz.bg"
    path.write_bytes(data)
    started = time.perf_counter()
    _program, diags = check_file(path, variant)  # any exception fails the test (hypothesis shows the input)
    elapsed = time.perf_counter() - started  # reported (the slowest input), not asserted: machines vary
    stats.count += 1
    if elapsed > stats.slowest_s:
        stats.slowest_s, stats.slowest_input = elapsed, data
    try:
        decoded: str | None = data.decode("utf-8-sig").replace("\r\n", "\n")
    except UnicodeDecodeError:
        decoded = None
    for d in diags:
        stats.codes[d.code] = stats.codes.get(d.code, 0) + 1
        for span in _spans(d):
            text = span.source.text
            assert 0 <= span.start <= span.end <= len(text), (d, span.start, span.end, len(text))
            line, col = span.line, span.column
            assert 1 <= line <= text.count("\n") + 1 and col >= 1, (d, line, col)
            if Path(span.path).resolve() == path.resolve() and decoded is not None and "\x00" not in decoded:
                assert text == decoded, f"{d.code} points into a text that is not the file's"


# ---------------------------------------------------------------- (a) grammar-driven generation

_TERMINALS = {t.name: t for t in lark_parser().terminals}


def terminal(name: str) -> st.SearchStrategy[str]:
    """A string that the grammar's terminal `name` matches, from the terminal's own pattern."""
    pattern = _TERMINALS[name].pattern
    if type(pattern).__name__ == "PatternStr":
        return st.just(pattern.value)
    return st.from_regex(pattern.value, fullmatch=True)


NAME_POOL = ["m", "k", "b", "x0", "M", "K", "D", "v", "w", "w_in", "g", "gear", "a", "b_", "J", "s", "p1",
             "drive", "load", "Gear", "Spring", "Shaft", "base", "heavy", "lossy", "ideal", "t", "pi", "e",
             "f", "q", "p", "q0", "p0", "ratio", "eta", "k_lib", "x", "speed"]
# st.one_of picks a branch uniformly: repeating a branch weights it. Mostly names that other
# statements refer to (so that references resolve and later checks run), sometimes fresh or reserved.
_pool = st.sampled_from(NAME_POOL)
names = st.one_of(*[_pool] * 12, terminal("NAME"), terminal("NAME"), st.sampled_from(sorted(KEYWORDS)))
UNITS = ["kg", "m", "s", "N", "N/m", "m/N", "N*s/m", "N*m", "N*m*s/rad", "kg*m^2", "rad/s", "V", "A", "ohm",
         "mH", "uF", "mF", "Pa", "m^3/s", "m^3/s/Pa^0.5", "L/s", "m^2", "kg/m^3", "m/s^2", "ms", "Hz", "rpm",
         "degC", "%", "1/s", "µm", "Ω", "kgg", "furlong", "m^", "N/(m*s)", "s^-1", "1"]
NUMBERS = ["0", "1", "2", "0.5", ".5", "1e-3", "2.5E+6", "100", "1e308", "1e999", "1.2.3", "1e", "1e+", "007",
           "3.", "9" * 40]
numbers = st.one_of(st.sampled_from(NUMBERS), st.integers(0, 10**6).map(str),
                    st.floats(0, 1e6, allow_nan=False).map(repr))
units = st.one_of(st.sampled_from(UNITS), terminal("NAME"))
quantities = st.one_of(numbers, st.builds(lambda n, sep, u: f"{n}{sep}{u}", numbers, st.sampled_from([" ", "", "  "]),
                                          units))
_good_strings = st.sampled_from(['"6208"', '"LSODA"', '"a \\"q\\" b"', '""', '"Radau"'])
strings = st.one_of(*[_good_strings] * 8, st.just('"bad \\q escape"'), terminal("STRING"))
paths = st.lists(names, min_size=1, max_size=3).map(".".join)

FUNCS = [*FUNCTIONS, "foo", "adaptive"]


def _expr_step(children: st.SearchStrategy[str]) -> st.SearchStrategy[str]:
    return st.one_of(
        st.builds(lambda a, op, b: f"{a} {op} {b}", children, st.sampled_from("+-*/^"), children),
        children.map(lambda a: f"-{a}"),
        children.map(lambda a: f"({a})"),
        st.builds(lambda f, args: f"{f}({', '.join(args)})", st.sampled_from(FUNCS),
                  st.lists(children, max_size=3)),
    )


exprs = st.recursive(st.one_of(quantities, quantities, quantities, paths, paths, strings), _expr_step, max_leaves=8)
unit_annotations = st.one_of(units, st.sampled_from(["1", "1/s", "N*m", "(m/s)^2", "kg*m^2"]))


def _opt(strategy: st.SearchStrategy[str], fmt: str = "{}") -> st.SearchStrategy[str]:
    return st.one_of(st.just(""), strategy.map(fmt.format))


params = st.builds(lambda n, u, v: f"param {n}{u}{v}", names, _opt(unit_annotations, " : {}"),
                   _opt(exprs, " = {}"))
KINDS = [k for k in PRIMITIVES if not k.isdigit()] + ["Gear", "Spring", "Shaft", "Bogus"]
ARG_KEYS = ["e", "f", "q0", "p0", "r", "m", "c", "n", "ratio", "eta", "k", "zz"]
args = st.one_of(exprs, st.builds(lambda k, v: f"{k} = {v}", st.sampled_from(ARG_KEYS), exprs))
arg_lists = st.lists(args, max_size=3).map(lambda a: f"({', '.join(a)})")
elements = st.builds(lambda n, k, a: f"{n} : {k}{a}", names, st.sampled_from(KINDS), _opt(arg_lists))
junctions = st.builds(lambda n, j: f"{n} : {j}", names, st.sampled_from(["0", "1", "0", "1", "2", "01"]))
arrows = st.one_of(terminal("ARROW"), st.sampled_from(["->", "->|", "|->"]))
vias = st.builds(lambda k, a: f" via {k}{a}", st.sampled_from([*VIA_KINDS, "magic"]),
                 _opt(st.sampled_from(["(fc = 50 Hz)", "(order = 2)", "(fc = 1 s)", "()", "(3)"])))
bonds = st.builds(lambda a, arrow, b, via: f"{a} {arrow} {b}{via}", paths, arrows, paths, _opt(vias))
signals = st.builds(lambda n, e: f"signal {n} = {e}", names, exprs)
imports = st.sampled_from(['import "lib.bg"', 'import "missing.bg"', 'import "fuzz.bg"',
                           'import "other_model.bg"', 'import ""', 'import "lib.bg"'])

body_statements = st.one_of(params, elements, junctions, bonds, signals)
fragments = st.lists(body_statements, max_size=5).map(lambda items: "{\n" + "".join(f"    {i}\n" for i in items)
                                                       + "  }")
fidelities = st.one_of(
    st.builds(lambda n, f: f"fidelity {n} {f}", names, fragments),
    st.builds(lambda n, ref, a: f"fidelity {n} : {ref}{a}", names,
              st.sampled_from(["bearing.skf", "gear.mesh", "x"]), _opt(arg_lists)),
)
component_items = st.one_of(
    st.builds(lambda n, d, c: f"port {n} : {d}{c}", names, st.sampled_from([*DOMAINS, "hydraulik"]),
              st.sampled_from(["", " effort_in", " flow_in", " sideways"])),
    st.builds(lambda n, u, v: f"input {n}{u}{v}", paths, _opt(unit_annotations, " : {}"), _opt(exprs, " = {}")),
    st.builds(lambda n, u: f"output {n}{u}", paths, _opt(unit_annotations, " : {}")),
    params,
    names.map("category {}".format),
    fidelities,
    names.map("default {}".format),
)
param_lists = st.lists(st.builds(lambda n, u, v: f"{n}{u}{v}", names, _opt(unit_annotations, " : {}"),
                                 _opt(exprs, " = {}")), max_size=3).map(lambda p: f"({', '.join(p)})")
components = st.builds(
    lambda n, p, doc, items: f"component {n}{p}{doc}\n" + "".join(f"  {i}\n" for i in items) + "end",
    names, _opt(param_lists), _opt(strings, " {}"), st.lists(component_items, max_size=6))
variant_items = st.one_of(
    st.builds(lambda pats, f: f"use {', '.join(pats)} = {f}",
              st.lists(st.one_of(names, terminal("PATTERN")), min_size=1, max_size=3), names),
    st.builds(lambda p, e: f"set {p} = {e}", paths, exprs),
)
variants = st.builds(
    lambda n, ext, doc, items: f"variant {n}{ext}{doc}\n" + "".join(f"  {i}\n" for i in items) + "end",
    names, _opt(names, " extends {}"), _opt(strings, " {}"), st.lists(variant_items, max_size=4))
setting_keys = st.one_of(st.sampled_from([*SIMULATE_KEYS, *COSIM_KEYS]), names)
settings_values = st.one_of(exprs, st.sampled_from(['"LSODA"', "Radau", "gauss_seidel", "adaptive(tol = 1e-3)",
                                                     "10 s", "1 ms", "-1 s", "0 s"]))
simulate_blocks = st.one_of(
    st.lists(st.builds(lambda k, v: f"{k} = {v}", setting_keys, settings_values), max_size=5).map(
        lambda s: "simulate { " + ", ".join(s) + " }"),
    st.lists(st.builds(lambda k, v: f"{k} = {v}", setting_keys, settings_values), max_size=5).map(
        lambda s: "simulate\n" + "".join(f"  {x}\n" for x in s) + "end"),
    st.builds(lambda a, b: f"simulate {{ t_end = {a}, cosim {{ scheme = gauss_seidel, macro_step = {b} }} }}",
              settings_values, settings_values),
)
statements = st.one_of(params, params, elements, elements, junctions, bonds, bonds, signals, components,
                       variants, simulate_blocks, imports)
headers = st.builds(lambda kind, n, doc: f"{kind} {n}{doc}", st.sampled_from(["model"] * 5 + ["library"]),
                    names, _opt(strings, " {}"))
comments = st.sampled_from(["", "", "  # a comment", " # é ü → Ω"])


@st.composite
def bulk(draw: st.DrawFn) -> str:
    """Many statements of one kind, linked: long chains and rings are where recursion and
    quadratic walks show (a chain of ~200 parameters once crashed the front end)."""
    n = draw(st.integers(100, 400))
    kind = draw(st.sampled_from(["param_chain", "param_ring", "variant_chain", "variant_ring", "bonds"]))
    if kind == "param_chain":
        op = draw(st.sampled_from(["", "2 * ", "1 kg + ", "-"]))
        return "".join(f"param q{i} = {op}q{i + 1}\n" for i in range(n)) + f"param q{n} = {draw(quantities)}"
    if kind == "param_ring":
        return "\n".join(f"param q{i} = q{(i + 1) % n}" for i in range(n))
    if kind.startswith("variant"):
        nxt = (lambda i: (i + 1) % n) if kind == "variant_ring" else (lambda i: i + 1)
        return "\n".join(f"variant u{i} extends u{nxt(i)}\n  set q0 = 1\nend" for i in range(n))
    return "\n".join([*(f"j{i} : {i % 2}" for i in range(n)), *(f"j{i} -> j{i + 1}" for i in range(n - 1)),
                      "M : I(1 kg)", f"j{n - 1} -> M"])


@st.composite
def generated_models(draw: st.DrawFn) -> bytes:
    """A plausible model; sometimes with a bulk block, sometimes corrupted by a few mutations."""
    lines = [draw(headers) + draw(comments)]
    for stmt in draw(st.lists(statements, max_size=14)):
        lines.append(stmt + draw(comments))
    if draw(st.integers(0, 15)) == 0:
        lines.insert(draw(st.integers(1, len(lines))), draw(bulk()))
    text = "\n".join(lines) + draw(st.sampled_from(["\n", "", "\n\n", "\r\n"]))
    data = text.encode("utf-8")
    if draw(st.integers(0, 5)) == 0:
        data = draw(mutated(st.just(data), max_ops=2))
    return data


# ---------------------------------------------------------------- (b) mutations

grammar_tokens = st.sampled_from(sorted(_TERMINALS)).flatmap(terminal)
unicode_chars = st.characters(blacklist_categories=("Cs",))


def _lines(data: bytes) -> list[bytes]:
    return data.split(b"\n")


def _apply(data: bytes, op: tuple) -> bytes:
    kind = op[0]
    lines = _lines(data)
    n = len(lines)
    if kind == "delete_line":
        del lines[op[1] % n]
        return b"\n".join(lines)
    if kind == "duplicate_line":
        i = op[1] % n
        lines.insert(i, lines[i])
        return b"\n".join(lines)
    if kind == "swap_lines":
        i, j = op[1] % n, op[2] % n
        lines[i], lines[j] = lines[j], lines[i]
        return b"\n".join(lines)
    if kind == "truncate":
        return data[: op[1] % (len(data) + 1)]
    if kind == "flip_bit":
        if not data:
            return data
        i = op[1] % len(data)
        return data[:i] + bytes([data[i] ^ (1 << op[2])]) + data[i + 1 :]
    # insertions: a grammar token or a random unicode text
    i = op[1] % (len(data) + 1)
    return data[:i] + op[2].encode("utf-8") + data[i:]


# Hypothesis favours 0; starting at 1 keeps the header line from being the target of most mutations.
positions = st.integers(1, 2**20)
mutation_ops = st.one_of(
    st.tuples(st.just("delete_line"), positions),
    st.tuples(st.just("duplicate_line"), positions),
    st.tuples(st.just("swap_lines"), positions, positions),
    st.tuples(st.just("truncate"), positions),
    st.tuples(st.just("flip_bit"), positions, st.integers(0, 7)),
    st.tuples(st.just("insert_token"), positions, grammar_tokens),
    st.tuples(st.just("insert_char"), positions, unicode_chars),
    st.tuples(st.just("insert_unicode"), positions, st.text(unicode_chars, min_size=1, max_size=8)),
)


def mutated(base: st.SearchStrategy[bytes], max_ops: int = 4) -> st.SearchStrategy[bytes]:
    @st.composite
    def build(draw: st.DrawFn) -> bytes:
        data = draw(base)
        for op in draw(st.lists(mutation_ops, min_size=1, max_size=max_ops)):
            data = _apply(data, op)
        return data
    return build()


mutated_examples = mutated(st.sampled_from(sorted(EXAMPLE_MODELS)).map(EXAMPLE_MODELS.__getitem__))
variant_names = st.sampled_from([None, None, None, "baseline", "heavy", "ideal_gear", "nope"])


# ---------------------------------------------------------------- the tests


def _run(name: str, strategy: st.SearchStrategy[bytes], workdir: Path) -> Stats:
    stats = Stats(name)

    @FUZZ_SETTINGS
    @given(data=strategy, variant=variant_names)
    def one(data: bytes, variant: str | None) -> None:
        check_input(data, workdir, stats, variant)

    one()
    print("\n" + stats.report())
    # hypothesis stops early only when it has exhausted the strategy, which these cannot be
    assert stats.count >= EXAMPLES_PER_TEST, stats.report()
    return stats


def test_fuzz_grammar_generated(workdir: Path):
    _run("grammar-generated", generated_models(), workdir)


def test_fuzz_mutated_examples(workdir: Path):
    _run("mutated examples", mutated_examples, workdir)


def test_examples_pass_the_property(workdir: Path):
    """The unmutated examples: the property holds and they are clean (so the fuzz starts from
    valid models, and the harness itself reports problems when there are some)."""
    stats = Stats("examples")
    for data in EXAMPLE_MODELS.values():
        path = workdir / "fuzz.bg"
        path.write_bytes(data)
        assert check_file(path)[1] == []
        check_input(data, workdir, stats)
    assert stats.count == len(EXAMPLE_MODELS)


def test_harness_sees_diagnostics(workdir: Path):
    """A known-bad input goes through the same harness and yields its diagnostics."""
    stats = Stats("bad")
    check_input(b"model m\nparam x = 1 kgg\nM M\n", workdir, stats)
    assert stats.codes == {"ES001": 1}
    check_input(b"model m\nparam x = 1 kgg\n", workdir, stats)
    assert stats.codes == {"ES001": 1, "EU001": 1}
