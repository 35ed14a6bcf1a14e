"""Studies built on the simulator: scene runs, the two-link study, sweeps, advice."""
