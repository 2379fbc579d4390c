"""Tolerances, limits and defaults in one place (no magic numbers scattered through stages)."""

from __future__ import annotations

#: Syntax errors reported per file before the parser gives up on it.
MAX_SYNTAX_ERRORS = 10
#: Diagnostics of one kind shown before the rest are summarised.
MAX_DIAGNOSTICS = 200
#: Largest candidate distance ratio accepted for a did-you-mean suggestion (difflib cutoff).
DID_YOU_MEAN_CUTOFF = 0.6
#: Deepest import chain followed before reporting (protects against runaway generated imports).
MAX_IMPORT_DEPTH = 64
