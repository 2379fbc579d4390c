"""The catalogue of diagnostic codes: stable, documented, one prefix per stage.

Contract: a code, once published, keeps its meaning; new problems get new codes. Every code a
stage emits must be listed here (a `Diagnostic` with an unknown code is a bug), and docs/language.md
lists them all (a test compares the two).

Prefixes: ES syntax and reading, ER names and structure (resolver), EU units, dimensions and
expressions, EV variants and fidelity selection, EC causality and equations, EX simulation.
W-codes are warnings, N-codes notes (what the compiler did for the model).
"""

from __future__ import annotations

CODES: dict[str, str] = {
    # ---- ES: reading and syntax
    "ES001": "unexpected token",
    "ES002": "unexpected end of file",
    "ES003": "unterminated string",
    "ES004": "malformed number",
    "ES005": "invalid character",
    "ES006": "missing `model` or `library` header",
    "ES007": "binary or non-UTF-8 file",
    "ES008": "empty file",
    "ES009": "file cannot be read",
    "ES010": "keyword used as a name",
    "ES011": "invalid junction (only `0` and `1` are junctions)",
    "ES012": "invalid escape or string",
    "ES020": "an unquoted import is not a library name (a path needs quotes)",
    "ES030": "input file is not a regular file (FIFO, device, socket)",
    "ES031": "input file larger than the limit",
    "ES040": "table file cannot be read",
    "ES041": "malformed table file (header, cell, row length)",
    "ES042": "table rows are not a grid (an axis not increasing, too few points, missing or extra rows)",
    # ---- ER: names, imports, structure
    "ER001": "undefined name",
    "ER002": "duplicate name",
    "ER003": "import not found",
    "ER004": "import cycle",
    "ER005": "bond or connection to an undefined port or signal",
    "ER006": "wrong number of element arguments",
    "ER007": "unknown or repeated argument",
    "ER008": "unknown element kind or component type",
    "ER009": "construct not allowed here",
    "ER010": "a library cannot be run; a model cannot be imported",
    "ER011": "missing required parameter",
    "ER012": "invalid port declaration",
    "ER013": "unknown built-in implementation",
    "ER014": "invalid fidelity or default",
    "ER015": "invalid connection (bond between signals, signal to a power port, strokes on a signal …)",
    "ER016": "invalid simulate setting",
    "ER017": "interface port not connected exactly once inside a fidelity",
    "ER018": "invalid `via` loop-breaker",
    "ER020": "library not found on the search path (`import NAME`)",
    "ER030": "unknown key in an operating point (`--at`)",
    "ER031": "missing or repeated key in an operating point (`--at`)",
    "ER032": "no evaluable loss law for this component type (`--at`)",
    "ER033": "malformed operating point (`--at`): an item is not `key = value`",
    "ER034": "the loss law refuses the operating point (unknown designation, missing catalogue data)",
    "ER050": "path leaves the model's directory tree while reads are confined",
    "ER051": "import of a file that is not a .bg file",
    "ER052": "data table that is not a .csv file",
    "ER060": "a variant named `default` (the name of the model as written)",
    "ER070": "FMU not found or not readable as an FMI 2.0 FMU",
    "ER071": "a port or signal of an FMU component is not mapped, or its mapping is malformed",
    "ER072": "FMU variable missing, not Real, of the wrong causality, or mapped twice",
    "ER073": "FMU variable's unit does not match the port or signal",
    "ER074": "a port mapped onto an FMU needs a fixed causality",
    "ER075": "the FMU lacks the interface asked for (co-simulation / model exchange without events)",
    "ER080": "name not defined inside a function (a function sees its parameters and locals only)",
    "ER081": "recursive function call",
    "ER082": "function or table named like a built-in function or constant",
    "ER083": "unknown out-of-range policy of a table",
    "ER090": "invalid `cycle` setting (a period, or an angle per cycle of a flow)",
    "ER091": "`cycle` counts the angle of an unknown signal or element",
    "ER092": "invalid `steady` setting",
    # ---- EU: units, dimensions, expressions
    "EU001": "unknown unit",
    "EU002": "dimension mismatch",
    "EU003": "invalid expression (unknown function, bad arguments, division by zero, non-finite value)",
    "EU004": "parameter defined in terms of itself",
    "EU005": "expression not allowed here (time or signals in a parameter, a string where a number is needed …)",
    "EU030": "invalid value in an operating point (`--at`): no number, missing or wrong unit, bad choice",
    "EU040": "wrong, missing or unknown arguments of a function or table",
    "EU041": "argument dimension differs from the parameter's unit (or the table axis's)",
    "EU042": "function result dimension differs from its declared unit",
    "EU043": "a condition where a number is needed, or a number where a condition is needed",
    "EU044": "table argument outside its axis (policy `outside error`)",
    # ---- EV: variants and fidelity selection
    "EV001": "variant extends an unknown variant",
    "EV002": "variant inheritance cycle",
    "EV003": "`use` of an undeclared fidelity",
    "EV004": "`use` or `set` target matches nothing",
    "EV005": "unknown variant",
    # ---- EC: causality and equations
    "EC001": "causal conflict",
    "EC002": "derivative causality (dependent storage element)",
    "EC003": "causal conflict: two effort sources on one 0-junction / two flow sources on one 1-junction",
    "EC004": "algebraic loop that cannot be solved",
    "EC005": "nonlinear law would need to be inverted",
    "EC006": "fixed causality of a component port cannot be met",
    "EC007": "element left unconnected or with the wrong number of bonds",
    # ---- EX: simulation
    "EX001": "simulation failed",
    "EX002": "invalid solver setting",
    "EX010": "output too large (estimated time-series size over the limit)",
    "EX011": "invalid step budget (`max_steps` not a whole number ≥ 1)",
    "EX012": "step budget exhausted",
    "EX013": "wall-time budget exceeded (`run --timeout`)",
    "EX014": "run interrupted (Ctrl-C, SIGTERM)",
    "EX015": "output directory locked by another run",
    # ---- ER095–ER097: command-line parameter overrides (`run --set`, study `set:`)
    "ER095": "malformed `--set NAME=VALUE`",
    "ER096": "`--set` of a parameter the model or instance does not have",
    "ER097": "`--set` of an instance the model does not have",
    # ---- EX09x: plots of stored runs
    "EX090": "`bgdsl plot` of a signal the stored run does not have",
    # ---- EX05x: analysis of stored results (bgdsl energy, bearing diagnostics)
    "EX050": "energy window outside the stored run",
    "EX051": "empty or reversed energy window",
    "EX052": "malformed energy window",
    "EX053": "stored run missing or without the cumulative energy columns",
    "EX030": "output directory cannot be created or written",
    "EX031": "batch larger than the limit on jobs",
    "EX070": "cannot export an FMU: the model has co-simulated units",
    "EX071": "cannot export an FMU: the model has no native (C) code",
    "EX072": "cannot export an FMU: no working C compiler or no FMI platform for this machine",
    "EX073": "FMU file name is not a valid model identifier",
    "EX074": "a model with an `fmu.interface` boundary cannot be run, only exported",
    "EX060": "invalid co-simulation coupling setting",
    "EX061": "co-simulation coupling iteration did not converge",
    "EX062": "coupling iteration needs a unit that can roll back",
    "EX063": "co-simulation initialisation did not converge",
    # ---- warnings
    "WR001": "unused parameter",
    "WR002": "element not connected",
    "WC001": "algebraic loop solved numerically",
    "WC002": "arbitrary causality choice",
    "WX001": "incomplete earlier result replaced",
    # ---- N: notes (what the compiler did for the model; not problems)
    "NC001": "dependent storage element merged into the state it is rigidly coupled to",
    "WX050": "energy window moved to the stored output grid",
    "WX051": "energy window without the co-simulated units' own energies",
    "WX052": "bearing rating life below the threshold",
    "WX053": "bearing static safety below the threshold",
    "WX054": "component energy residual large against its own energy",
    "WX080": "cyclic steady state not reached within `max_cycles`",
    "WX081": "cycle boundaries between output steps: energies there interpolated",
    "WX082": "fewer whole cycles in the run than asked for",
}


def title(code: str) -> str:
    return CODES[code]
