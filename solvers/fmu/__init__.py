"""FMUs as co-simulation units (FMI 2.0 co-simulation and model exchange, loaded with FMPy)."""
