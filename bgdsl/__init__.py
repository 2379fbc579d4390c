"""bgdsl — causal bond-graph models in text, compiled and simulated for energy analysis of machinery."""

__version__ = "0.1.0"
