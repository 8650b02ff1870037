"""Offline runs: simulate with a controller callable, batched frequency sweeps, metrics."""
