"""Training: the pure training functions, their compiled programs, the run driver and its hooks,
sweeps, devices, checkpoints."""
