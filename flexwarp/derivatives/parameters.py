"""Parameters of the derivatives: linear directions in the model's stiffness, mass, load and damping arrays
(docs/derivatives_adjoint.md §2).

A parameter theta_k moves model fields along fixed directions, field = base + sum_k theta_k D_k, with theta = 0 the
model as built. The step residual is linear in every supported field (elastic forces in elem_stiffness, inertia and
gravity in node_mass / elem_mass, dead loads in node_load, viscous joint forces in joint_damping, joint spring
forces in joint_stiffness), so dR/dtheta_k is exactly R(field + D_k) - R(field) (computed by assembling with the
shifted field).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import warp as wp

from flexwarp.errors import InputError
from flexwarp.model import WARP_DTYPES, Model

DESIGN_FIELDS = ("elem_stiffness", "elem_mass", "node_mass", "node_load", "joint_damping")
"""Fields Param.design moves by default."""
PARAM_FIELDS = DESIGN_FIELDS + ("joint_stiffness",)
"""Model fields a Param may move (the residual is linear in each; joint_stiffness: the spring force k (q - rest))."""


def point_mass_matrix(offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Body-frame 6x6 mass of 1 kg at `offset` [m] in the node frame, twist order [u; w] (builder.add_mass)."""
    c = np.array([[0, -offset[2], offset[1]], [offset[2], 0, -offset[0]], [-offset[1], offset[0], 0]], float)
    m6 = np.zeros((6, 6))
    m6[:3, :3] = np.eye(3)
    m6[:3, 3:] = -c
    m6[3:, :3] = c
    m6[3:, 3:] = -c @ c
    return m6


@dataclass
class Param:
    """One parameter theta: field = base + theta * direction for each field in `terms`.

    terms maps a field of PARAM_FIELDS to a direction array of that field's per-instance shape (ne, 6, 6) etc.,
    or (B, ...) per instance, or to a callable base -> direction (resolved against the model's base arrays, shape
    (B, ...)). Use the constructors: Param.scale (relative change of a field on some items), Param.payload (a
    point mass in kg), Param.direction (any direction)."""

    name: str
    terms: dict = field(default_factory=dict)

    @staticmethod
    def scale(field_name: str, items=None, name: str | None = None) -> "Param":
        """Relative change of `field_name` on `items` (element, node or joint indices; None = all): theta = 0.1 is
        +10 % (e.g. Param.scale("elem_stiffness") is a Young's-modulus scale of every beam)."""
        def direction(base, items=items):
            d = np.zeros_like(base)
            sel = slice(None) if items is None else np.asarray(items, int)
            d[:, sel] = base[:, sel]
            return d
        return Param(name or f"{field_name}_scale", {field_name: direction})

    @staticmethod
    def payload(node: int, offset=(0.0, 0.0, 0.0), name: str | None = None) -> "Param":
        """Point mass [kg] added at `offset` [m] in the frame of `node` (theta = payload mass change)."""
        m6 = point_mass_matrix(offset)

        def direction(base):
            d = np.zeros_like(base)
            d[:, node] = m6
            return d
        return Param(name or f"payload_{node}", {"node_mass": direction})

    @staticmethod
    def design(name: str, builder_fn, value: float, step: float | None = None, fields=DESIGN_FIELDS) -> "Param":
        """A design variable of a scene (a tube diameter, a wall thickness, a material constant): the direction is
        the central difference (builder_fn(value + step) - builder_fn(value - step)) / (2 step) of the builders'
        stiffness, mass, load and damping arrays (SceneBuilder.instance_arrays). It is exact where the arrays are
        at most quadratic in the variable (areas, masses) and O(step^2) otherwise (second moments); lengths and
        frames are not moved (they must not depend on the variable). builder_fn returns a SceneBuilder (or a
        (builder, handles) tuple); theta = 1 is one unit of the variable."""
        h = step if step is not None else 1e-4 * max(abs(value), 1e-3)

        def arrays(x):
            bb = builder_fn(x)
            return (bb[0] if isinstance(bb, tuple) else bb).instance_arrays()
        ap, am, a0 = arrays(value + h), arrays(value - h), arrays(value)
        for f in ("elem_length", "elem_d0", "joint_frame_parent", "joint_frame_child", "joint_axes"):
            if not (np.allclose(ap[f], a0[f], rtol=0, atol=1e-12) and np.allclose(am[f], a0[f], rtol=0, atol=1e-12)):
                raise InputError(f"Param.design {name!r}: the variable moves {f}, which a parameter cannot move")
        return Param(name, {f: (ap[f] - am[f]) / (2 * h) for f in fields})

    @staticmethod
    def direction(name: str, **terms) -> "Param":
        """Any direction: Param.direction("tube", elem_stiffness=dK, node_mass=dM)."""
        return Param(name, dict(terms))


class ParamSet:
    """The parameters of a rollout bound to a model: owns per-instance (B, ...) copies of the moved fields in a
    shallow copy of the model (the caller's model is untouched), sets theta and gives the shifted models used for
    dR/dtheta."""

    def __init__(self, model: Model, params):
        self.params = list(params)
        names = [p.name for p in self.params]
        if len(set(names)) != len(names):
            raise InputError(f"parameter names must be unique, got {names}")
        b = model.batch
        fields = sorted({f for p in self.params for f in p.terms})
        for f in fields:
            if f not in PARAM_FIELDS:
                raise InputError(f"parameter field must be one of {PARAM_FIELDS}, got {f!r}")
        self.base = {f: self._per_instance(getattr(model, f).numpy(), b) for f in fields}
        self.dirs = [{f: self._resolve(f, d, b) for f, d in p.terms.items()} for p in self.params]
        dev = model.device
        arrays = {f: wp.array(self.base[f], dtype=WARP_DTYPES[f], device=dev) for f in fields}
        self.model = dataclasses.replace(model, **arrays)
        self.theta = np.zeros((b, len(self.params)))
        # one model per parameter with its fields at current + D_k; arrays kept (updated in place by set)
        self._shifted = [
            dataclasses.replace(self.model, **{f: wp.array(self.base[f] + d, dtype=WARP_DTYPES[f], device=dev)
                                               for f, d in dirs.items()})
            for dirs in self.dirs]

    @staticmethod
    def _per_instance(a, b):
        return np.ascontiguousarray(np.broadcast_to(a, (b,) + a.shape[1:])).copy()

    def _resolve(self, f, d, b):
        d = d(self.base[f].copy()) if callable(d) else np.asarray(d, float)
        if d.shape == self.base[f].shape[1:]:
            d = d[None]
        if d.shape[1:] != self.base[f].shape[1:] or d.shape[0] not in (1, b):
            raise InputError(f"parameter direction for {f}: shape {d.shape} does not match {self.base[f].shape}")
        return np.broadcast_to(d, self.base[f].shape).copy()

    @property
    def count(self) -> int:
        return len(self.params)

    def values(self, theta) -> dict:
        """Field values at theta (B, P)."""
        out = {f: v.copy() for f, v in self.base.items()}
        for k, dirs in enumerate(self.dirs):
            for f, d in dirs.items():
                out[f] += theta[:, k].reshape((-1,) + (1,) * (d.ndim - 1)) * d
        return out

    def set(self, theta):
        """Sets theta (B, P) (or (P,), broadcast) in the model's arrays and the shifted models', in place (captured
        graphs see it)."""
        theta = np.broadcast_to(np.asarray(theta, float), self.theta.shape).copy()
        self.theta = theta
        dev = self.model.device
        cur = self.values(theta)
        for f, v in cur.items():
            getattr(self.model, f).assign(wp.array(v, dtype=WARP_DTYPES[f], device=dev))
        for mk, dirs in zip(self._shifted, self.dirs):
            for f, d in dirs.items():
                getattr(mk, f).assign(wp.array(cur[f] + d, dtype=WARP_DTYPES[f], device=dev))

    def shifted_models(self):
        """One model per parameter with its fields at current + D_k (dR/dtheta_k = R(shifted) - R(current))."""
        return self._shifted
