"""The moving target of Elastica-RL case 1 (3D tracking, mode 4; Naughton et al. 2021, GazzolaLab/Elastica-RL-control
Case1/set_environment.py): a sphere that starts at a uniform random point of a box, moves at constant speed in a
random direction, draws a new direction every `interval` seconds and is reflected by the walls of the box (a
velocity component flips when the sphere, of radius `radius`, crosses a wall). Directions as there:
v = speed (cos a sin b, sin a sin b, cos b) with a, b uniform in [0, 2 pi). Batched torch, float64.
"""
from __future__ import annotations

import math

import torch

from flexwarp.errors import InputError


def check_box(box) -> tuple:
    """(xmin, xmax, ymin, ymax, zmin, zmax) [m] with min < max."""
    try:
        b = tuple(float(x) for x in box)
    except (TypeError, ValueError):
        b = ()
    if len(b) != 6 or not all(math.isfinite(x) for x in b) or any(b[2 * i] >= b[2 * i + 1] for i in range(3)):
        raise InputError(f"target_box must be 6 finite numbers (xmin, xmax, ymin, ymax, zmin, zmax) with min < max, "
                         f"got {box!r}")
    return b


class MovingTarget:
    """Positions and velocities (B, 3) of B targets; `advance(dt, rows_due)` moves them by dt."""

    def __init__(self, num_envs: int, box, speed: float, interval: float, radius: float, device, generator):
        self.box = check_box(box)
        for name, v in (("target_speed", speed), ("target_interval", interval), ("target_radius", radius)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InputError(f"{name} must be a finite number >= 0, got {v!r}")
        if interval <= 0:
            raise InputError(f"target_interval must be > 0 [s], got {interval!r}")
        self.speed, self.interval, self.radius = float(speed), float(interval), float(radius)
        self.device, self.gen = device, generator
        z = lambda: torch.zeros((num_envs, 3), dtype=torch.float64, device=device)  # noqa: E731
        self.position, self.velocity = z(), z()
        self.clock = torch.zeros(num_envs, dtype=torch.float64, device=device)
        lo = torch.tensor(self.box[0::2], dtype=torch.float64, device=device)
        hi = torch.tensor(self.box[1::2], dtype=torch.float64, device=device)
        self.lo, self.hi = lo, hi

    def _rand(self, shape):
        return torch.rand(shape, generator=self.gen, dtype=torch.float64).to(self.device)

    def _directions(self, k: int) -> torch.Tensor:
        a, b = 2 * math.pi * self._rand(k), 2 * math.pi * self._rand(k)
        return self.speed * torch.stack([torch.cos(a) * torch.sin(b), torch.sin(a) * torch.sin(b), torch.cos(b)], 1)

    def reset(self, rows: torch.Tensor):
        k = rows.numel()
        if k == 0:
            return
        self.position[rows] = self.lo + (self.hi - self.lo) * self._rand((k, 3))
        self.velocity[rows] = self._directions(k)
        self.clock[rows] = 0

    def advance(self, dt: float):
        """Moves every target by dt, reflects it at the walls, and redraws directions where `interval` elapsed."""
        self.position += dt * self.velocity
        out = ((self.position - self.radius < self.lo) & (self.velocity < 0)) | \
              ((self.position + self.radius > self.hi) & (self.velocity > 0))
        self.velocity = torch.where(out, -self.velocity, self.velocity)
        self.clock += dt
        due = self.clock >= self.interval - 1e-12
        if bool(due.any()):
            rows = due.nonzero().flatten()
            self.velocity[rows] = self._directions(rows.numel())
            self.clock[rows] = 0
