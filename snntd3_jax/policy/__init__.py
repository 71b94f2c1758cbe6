"""A trained actor as a product of its own: its files, loading, evaluation, IMU following, sim-to-sim,
the energy proxy and NIR export."""
