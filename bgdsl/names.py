"""Name helpers shared by the stages: did-you-mean suggestions."""

from __future__ import annotations

import difflib
from collections.abc import Iterable

from bgdsl.constants import DID_YOU_MEAN_CUTOFF


def closest(name: str, candidates: Iterable[str]) -> str | None:
    """The candidate most similar to `name` (difflib ratio ≥ DID_YOU_MEAN_CUTOFF), if any."""
    pool = [c for c in candidates if c != name]
    lower = {c.lower(): c for c in pool}
    if name.lower() in lower:  # a case slip is the likeliest typo
        return lower[name.lower()]
    found = difflib.get_close_matches(name, pool, n=1, cutoff=DID_YOU_MEAN_CUTOFF)
    return found[0] if found else None


def did_you_mean(name: str, candidates: Iterable[str]) -> str | None:
    """`did you mean `x`?` or None."""
    best = closest(name, candidates)
    return f"did you mean `{best}`?" if best else None
