"""Native (C) back end: the generated RHS, the library's run-time functions and an RK45 integrator
compiled with the machine's C compiler, so an integration runs without a Python call per step.

The Python back end (bgdsl.compiler.codegen) stays the reference: every C kernel has a Python twin
in bgdsl/library and tests hold the two equal; a model the native back end cannot take (a function
without a C twin, an algebraic loop, no C compiler) runs in Python, with the reason recorded.
"""
