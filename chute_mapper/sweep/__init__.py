"""Sweeps: plans of training and evaluation jobs, run serially or on Ray (docs/sweeps.md)."""
