"""Sweeps: a scenario over a grid of keys and seeds, on all cores or Dask, and its operability (docs/sweeps.md)."""
