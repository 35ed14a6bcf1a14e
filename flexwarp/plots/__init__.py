"""Figures of runs, studies and sweeps."""
