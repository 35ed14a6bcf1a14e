"""The sample table of a sweep: uniform numbers from the sampler, mapped through each parameter's inverse CDF
(or the Cartesian grid). Same (sampler, seed, distributions) -> the same table."""
from __future__ import annotations

import numpy as np

from flexwarp.studies.sweep.config import SweepConfig

QMC_SAMPLERS = ("lhs", "sobol")


def unit_samples(sampler: str, n: int, d: int, seed: int) -> np.ndarray:
    """(n, d) numbers in [0, 1): "random" (numpy PCG64), "lhs" / "sobol" (scipy.stats.qmc, scrambled). Sobol
    sequences are balanced only for n a power of two (scipy warns otherwise)."""
    if sampler not in ("random",) + QMC_SAMPLERS:
        raise ValueError(f"unit_samples: sampler must be random, lhs or sobol, got {sampler!r}")
    if d == 0:
        return np.zeros((n, 0))
    if sampler == "random":
        return np.random.default_rng(seed).random((n, d))
    from scipy.stats import qmc

    cls = qmc.LatinHypercube if sampler == "lhs" else qmc.Sobol
    try:
        eng = cls(d, scramble=True, rng=np.random.default_rng(seed))
    except TypeError:  # scipy < 1.15
        eng = cls(d, scramble=True, seed=np.random.default_rng(seed))
    return eng.random(n)


def sample_values(config: SweepConfig) -> np.ndarray:
    """(samples, n_params) parameter values, columns in config.param_names order."""
    names = config.param_names
    if config.sampler == "grid":
        axes = [config.params[k].grid_values() for k in names]
        if not axes:
            return np.zeros((1, 0))
        mesh = np.meshgrid(*axes, indexing="ij")
        return np.stack([m.reshape(-1) for m in mesh], axis=1)
    u = unit_samples(config.sampler, config.samples, len(names), config.seed)
    return np.stack([config.params[k].ppf(u[:, i]) for i, k in enumerate(names)], axis=1) if names else u
