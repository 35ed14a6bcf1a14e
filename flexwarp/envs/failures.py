"""Failure codes of the environments (info["failure"]): the solver's Status codes 1..3, then the env's own checks."""
from __future__ import annotations

import torch

from flexwarp.kernels.codes import Status

FAILURE_NONFINITE = 4  # a non-finite observation or velocity
FAILURE_BOUND = 5  # |observation| above the env's state_bound
FAILURE_NAMES = {0: "", **{int(s): s.text for s in Status if s != Status.OK},
                 FAILURE_NONFINITE: "non-finite observation", FAILURE_BOUND: "state bound exceeded"}
assert max(Status) < FAILURE_NONFINITE, "the env's failure codes must follow the solver's status codes"


def failure_codes(status: torch.Tensor, obs: torch.Tensor, velocity: torch.Tensor, state_bound: float) -> torch.Tensor:
    """Failure code (B,) int64 per instance: the solver status if not ok, else FAILURE_NONFINITE, else
    FAILURE_BOUND, else 0. obs: float64 observation rows; velocity: State.v rows."""
    status = status.to(torch.int64)
    finite = torch.isfinite(obs).all(dim=1) & torch.isfinite(velocity).all(dim=1)
    bounded = (obs.abs() <= state_bound).all(dim=1)
    return torch.where(status != 0, status,
                       torch.where(~finite, FAILURE_NONFINITE, torch.where(~bounded, FAILURE_BOUND, 0)))


def failure_reasons(failure: torch.Tensor) -> list[str]:
    """Text per instance ("" where it did not fail)."""
    if not bool((failure != 0).any()):
        return [""] * failure.shape[0]
    return [FAILURE_NAMES[int(c)] for c in failure.tolist()]
