"""Vehicle models: the abstract single-track tractor-semitrailer and the open reference model."""
