"""Diagnostics at the user's line: what goes wrong inside a component instance is reported where
the user wrote the instance (or the argument that causes it), with notes down to the library
line where it arises.

Contract: pure functions from diagnostics to diagnostics; they never drop one. A diagnostic whose
span already lies inside the instance's own statement (an argument's column) is kept as it is.
`at_instance` moves a diagnostic raised while an instance was expanded (its parameters evaluated
with the user's arguments, its fragment or built-in expanded) onto that instance; applied at every
level of nesting, the notes lead from the outermost instance down to the library line.
`at_owner` does the same after elaboration, for a diagnostic about an element that belongs to an
instance (`FlatElement.owner`), e.g. the warnings of causality and equation sorting.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

from bgdsl.diagnostics import Diagnostic, Note
from bgdsl.ir.bondgraph import Instance
from bgdsl.source import Span


def _within(inner: Span | None, outer: Span) -> bool:
    return inner is not None and inner.path == outer.path and outer.start <= inner.start < outer.end


def at_instance(diag: Diagnostic, instance_span: Span, what: str, primary: Span | None = None) -> Diagnostic:
    """`diag` (raised inside an instance) at `primary` (an argument) or else `instance_span`, with a
    note `what` at the place it arose. Unchanged when it already points into the instance line."""
    if diag.span is None or _within(diag.span, instance_span):
        return diag
    where = primary if primary is not None else instance_span
    return replace(diag, span=where, label=None, notes=(Note(what, diag.span), *diag.notes))


def instance_chain(instances: Mapping[str, Instance], owner: str | None) -> list[Instance]:
    """The instances that contain `owner` and `owner` itself, outermost first."""
    chain: list[Instance] = []
    while owner is not None and owner in instances:
        chain.append(instances[owner])
        owner = instances[owner].owner
    return chain[::-1]


def at_owner(diag: Diagnostic, instances: Mapping[str, Instance], owner: str | None) -> Diagnostic:
    """`diag`, about an element of instance `owner`, at the outermost instance that contains it
    (the user's line), with a note at each nested instance and at the library line; its help
    becomes the innermost declared `loop_hint` when there is one (the setting that removes it)."""
    chain = instance_chain(instances, owner)
    if not chain or diag.span is None:
        return diag
    notes = [Note(f"inside `{inst.name}` ({inst.type_name}, fidelity `{inst.fidelity}`), declared here",
                  inst.span) for inst in chain[1:]]
    notes.append(Note(f"it arises here, in fidelity `{chain[-1].fidelity}` of `{chain[-1].type_name}`",
                      diag.span))
    hint = next((inst.loop_hint for inst in reversed(chain) if inst.loop_hint), None)
    return replace(diag, span=chain[0].span, label=None, notes=(*notes, *diag.notes),
                   help=hint if hint else diag.help)
