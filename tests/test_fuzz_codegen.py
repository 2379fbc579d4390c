"""Mutants of the shipped models carried through check, code generation and a short run.

The contract under test (issue #21): what `bgdsl check` accepts compiles and runs. A seeded mutator
makes token substitutions in every `models/examples/*.bg` and in the loom and its libraries —
function names (`hypot` → `tanhh`), units, numbers (0, 1e308, …), operators and deleted call
arguments — and each mutant goes through what `bgdsl check` does (front end, then elaboration,
causality and equations of the model as written). A mutant that fails there must fail with
diagnostics, never an exception (which the command line turns into exit 70). A mutant that checks
clean must then generate Python (loaded), generate C (a `NativeUnsupported` reason is fine: the
model then runs in Python) and run for a tiny interval, where the solver may fail for a reason
of the model (a division by zero, a non-finite derivative), never for a bug in the generated code
(NameError, TypeError …).

Two modes: the default (CI) takes a few mutants per model; `pytest -m slow
tests/test_fuzz_codegen.py` takes many per model, half of them with two substitutions, mutants of
the loom's libraries and every variant of the loom (README.md names the command).
"""

from __future__ import annotations

import contextlib
import random
import re
import shutil
from pathlib import Path

import pytest

from bgdsl.compiler.check import check_file
from bgdsl.compiler.expr import FUNCTIONS
from bgdsl.compiler.pipeline import check_variants, compile_program
from bgdsl.diagnostics import CompileError
from bgdsl.native.cgen import NativeUnsupported, generate_c
from bgdsl.runner.simulate import simulate

MODELS = Path(__file__).resolve().parent.parent / "models"
EXAMPLES = sorted(p.name for p in (MODELS / "examples").glob("*.bg"))
LIBRARIES = sorted(p.name for p in (MODELS / "lib").glob("*.bg"))

_FUNC = re.compile(r"\b(" + "|".join(sorted(FUNCTIONS, key=len, reverse=True)) + r")(?=\()")
_UNIT = re.compile(r"(?<=\d )(N\*m\*s/rad|N\*m|kg\*m\^2|rad/s|N\*s/m|rpm|kg|mm|ms|Hz|N|m|s|V|A|W)\b")
_NUMBER = re.compile(r"(?<![\w.])\d+\.?\d*(?:[eE][+-]?\d+)?(?![\w.])")
_OPERATOR = re.compile(r"(?<= )[-+*/](?= )")
_ARGUMENT = re.compile(r",\s*[^,()\n]+(?=[,)])")

FUNCTION_NAMES = [*FUNCTIONS, "sinn", "tanhh", "hypo", "sqr", "expp", "ln"]
UNITS = ["V", "s", "m", "N*m", "kg", "rad/s", "A", "N", "Pa", "1/s", "Nm", "degC"]
NUMBERS = ["0", "1e308", "1e-308", "1e308 * 10", "-1", "2.5", "0.0", "1e300 * 1e300"]
OPERATORS = ["+", "-", "*", "/", "^"]

#: Exceptions inside the generated code that can only be a code-generation bug; the arithmetic
#: ones (ZeroDivisionError, ValueError of a math domain, OverflowError) are the model's.
BUG_EXCEPTIONS = ("NameError", "TypeError", "KeyError", "AttributeError", "IndexError", "SyntaxError",
                  "UnboundLocalError", "ImportError")

#: Rules that could rewrite nothing in a text are skipped; each returns the mutant and what it did.
RULES = ("function", "unit", "number", "operator", "argument")


def mutate(text: str, rng: random.Random) -> tuple[str, str]:
    """One token substitution in `text` (a rule that finds nothing falls through to the next)."""
    rules = list(RULES)
    rng.shuffle(rules)
    for rule in rules:
        pattern, choices = {"function": (_FUNC, FUNCTION_NAMES), "unit": (_UNIT, UNITS),
                            "number": (_NUMBER, NUMBERS), "operator": (_OPERATOR, OPERATORS),
                            "argument": (_ARGUMENT, [""])}[rule]
        matches = list(pattern.finditer(text))
        if not matches:
            continue
        m = rng.choice(matches)
        new = rng.choice(choices)
        line = text.count("\n", 0, m.start()) + 1
        return text[:m.start()] + new + text[m.end():], f"{rule}: line {line}: `{m.group(0)}` → `{new}`"
    return text, "unchanged"


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    """A private copy of models/ (mutants are written into it, next to the files they import)."""
    root = tmp_path_factory.mktemp("fuzz") / "models"
    shutil.copytree(MODELS, root)
    return root


def carry(model: Path, all_variants: bool) -> str:
    """Check a model as `bgdsl check` does; when clean, compile it, generate C and run it briefly.
    Returns what happened ("errors", "ran", "run failed: …"); raises AssertionError for a bug."""
    program, diags = check_file(model)
    if program is None or any(d.is_error for d in diags):
        return "errors"
    later = check_variants(program, None if all_variants else [None])
    if any(d.is_error for d in later):
        return "errors"
    try:
        compiled = compile_program(program, None, warnings=diags)
    except CompileError as exc:
        raise AssertionError(f"check was clean but compiling failed: {exc}") from exc
    with contextlib.suppress(NativeUnsupported):  # the model then runs in Python
        generate_c(compiled.system, True, tuple(compiled.code.module.EXT_INPUTS))
    if compiled.graph.cosim:
        return "checked (co-simulated: no short run)"
    t0 = float(compiled.graph.settings.get("t_start", 0.0))
    _settings, ode = simulate(compiled, {"t_end": t0 + 1e-4, "output_step": 5e-5, "method": "LSODA",
                                         "max_step": 1e-4})
    if ode.ok:
        return "ran"
    reason = ode.failure.reason if ode.failure is not None else "?"
    assert not any(name in reason for name in BUG_EXCEPTIONS), f"generated code failed: {reason}"
    return f"run failed: {reason}"


def _fuzz(target: Path, model: Path, seed: int, count: int, all_variants: bool,
          second: float = 0.0) -> None:
    """`count` mutants of `target` (the model itself or a library it imports), each carried
    through `carry(model)`; with probability `second` a mutant gets a second substitution. The
    target's text is restored afterwards."""
    rng = random.Random(seed)
    original = target.read_text(encoding="utf-8")
    try:
        for _ in range(count):
            text, what = mutate(original, rng)
            if rng.random() < second:
                text, more = mutate(text, rng)
                what = f"{what}; {more}"
            target.write_text(text, encoding="utf-8")
            try:
                carry(model, all_variants)
            except AssertionError as exc:
                raise AssertionError(f"{target.name} mutant ({what}): {exc}") from None
            except Exception as exc:  # exit 70 on the command line
                raise AssertionError(f"{target.name} mutant ({what}) raised "
                                     f"{type(exc).__name__}: {exc}") from exc
    finally:
        target.write_text(original, encoding="utf-8")


@pytest.mark.parametrize("name", EXAMPLES)
def test_mutants_of_examples(tree: Path, name: str):
    path = tree / "examples" / name
    _fuzz(path, path, seed=sum(map(ord, name)), count=6, all_variants=False)


def test_mutants_of_the_loom(tree: Path):
    path = tree / "loom.bg"
    _fuzz(path, path, seed=21, count=3, all_variants=False)


@pytest.mark.slow
@pytest.mark.parametrize("name", EXAMPLES)
def test_many_mutants_of_examples(tree: Path, name: str):
    path = tree / "examples" / name
    _fuzz(path, path, seed=1000 + sum(map(ord, name)), count=120, all_variants=True,
          second=0.5)


@pytest.mark.slow
def test_many_mutants_of_the_loom(tree: Path):
    path = tree / "loom.bg"
    _fuzz(path, path, seed=2100, count=60, all_variants=True, second=0.5)


@pytest.mark.slow
@pytest.mark.parametrize("name", LIBRARIES)
def test_mutants_of_the_loom_libraries(tree: Path, name: str):
    _fuzz(tree / "lib" / name, tree / "loom.bg", seed=3100 + sum(map(ord, name)), count=25,
          all_variants=False, second=0.5)


def test_the_mutator_makes_each_kind_of_change():
    """The mutator is not a no-op: over a few seeds on the loom it uses every rule."""
    text = (MODELS / "loom.bg").read_text(encoding="utf-8")
    seen = {mutate(text, random.Random(seed))[1].split(":")[0] for seed in range(60)}
    assert seen == set(RULES)
