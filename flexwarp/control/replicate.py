"""Rollouts from a state: copy each of P plant instances into K rollout instances on the device.

Controller row r = b K + k gets plant row b. Every State field is viewed as a (rows, width) array of its scalar
type (float64 or int32; 4x4 poses and vec3 targets are 16 and 3 scalars) and gathered column by column,
out[r, i] = in[r // K, col[i]] (col[i] = -1 writes 0), by one kernel launch per field; nothing passes through the
host. With the identity column maps (same model) the copy is bitwise. For a controller on a coarser mesh of the
same mechanism, `NodeMap` sends every controller node to the plant node at the same material point (the plant's
elements per link a multiple of the controller's): its pose and its body-frame twist, acceleration and
pseudo-acceleration are the plant's there, and the joint coordinates, rates and multipliers are copied as they are.
Per-element inputs (rest-strain, follower moments) of a different mesh are zeroed.
"""
from __future__ import annotations

from dataclasses import fields

import numpy as np
import warp as wp

from flexwarp.errors import InputError
from flexwarp.model import State

_SCALAR = {wp.float64: (wp.float64, 1), wp.int32: (wp.int32, 1), wp.mat44d: (wp.float64, 16),
           wp.vec3d: (wp.float64, 3)}


@wp.kernel
def gather_rows_f64(
    # Model:
    k_rep: int,
    col: wp.array(dtype=int),
    # Data in:
    src_in: wp.array2d(dtype=wp.float64),
    # Data out:
    dst_out: wp.array2d(dtype=wp.float64),
):
    r, i = wp.tid()
    c = col[i]
    if c >= 0:
        dst_out[r, i] = src_in[r // k_rep, c]
    else:
        dst_out[r, i] = wp.float64(0.0)


@wp.kernel
def gather_rows_i32(
    # Model:
    k_rep: int,
    col: wp.array(dtype=int),
    # Data in:
    src_in: wp.array2d(dtype=wp.int32),
    # Data out:
    dst_out: wp.array2d(dtype=wp.int32),
):
    r, i = wp.tid()
    c = col[i]
    if c >= 0:
        dst_out[r, i] = src_in[r // k_rep, c]
    else:
        dst_out[r, i] = wp.int32(0)


def flat_view(arr: wp.array) -> wp.array:
    """(rows, width) scalar view of a contiguous State field (no copy)."""
    if arr.dtype not in _SCALAR:
        raise InputError(f"replicate: unsupported State dtype {arr.dtype}")
    if not arr.is_contiguous:
        raise InputError("replicate: State fields must be contiguous")
    scalar, n = _SCALAR[arr.dtype]
    rows = arr.shape[0]
    width = (arr.size // rows) * n
    return wp.array(ptr=arr.ptr, dtype=scalar, shape=(rows, width), device=arr.device)


class NodeMap:
    """Column maps plant State -> controller State.

    NodeMap.identity(state) for the same model; NodeMap.nodes(plant_state, ctrl_state, node_of, njc) where
    node_of[c] is the plant node of controller node c (same material point) and njc the passive coordinates
    (equal in both models)."""

    def __init__(self, cols: dict):
        self.cols = cols

    @staticmethod
    def identity(state: State) -> "NodeMap":
        return NodeMap({f.name: np.arange(flat_view(getattr(state, f.name)).shape[1]) for f in fields(state)})

    @staticmethod
    def nodes(plant: State, ctrl: State, node_of, njc: int) -> "NodeMap":
        node_of = np.asarray(node_of, dtype=np.int64)
        nn_p, nn_c = plant.pose.shape[1], ctrl.pose.shape[1]
        if node_of.shape != (nn_c,) or node_of.min() < 0 or node_of.max() >= nn_p:
            raise InputError(f"node map must give a plant node in 0..{nn_p - 1} for each of {nn_c} controller nodes")
        cols = {}
        for f in fields(ctrl):
            w_c = flat_view(getattr(ctrl, f.name)).shape[1]
            w_p = flat_view(getattr(plant, f.name)).shape[1]
            if f.name == "pose":
                c = (16 * node_of[:, None] + np.arange(16)).reshape(-1)
            elif f.name in ("v", "vdot", "a"):
                nodes = (6 * node_of[:, None] + np.arange(6)).reshape(-1)
                c = np.concatenate([nodes, 6 * nn_p + np.arange(w_c - 6 * nn_c)])
            elif w_c == w_p and f.name not in ("strain_input", "moment_input"):
                c = np.arange(w_c)
            else:
                c = np.full(w_c, -1)
            cols[f.name] = c
        if cols["q"].size and njc > cols["q"].size:
            raise InputError("controller and plant must have the same passive joint coordinates")
        return NodeMap(cols)


class Replicator:
    """Copies P plant rows into P K controller rows (row b K + k <- b) on the device.

    rep = Replicator(plant_state, ctrl_state, k, node_map=None); rep(plant_state, ctrl_state)."""

    def __init__(self, plant: State, ctrl: State, k: int, node_map: NodeMap | None = None):
        if not (isinstance(k, (int, np.integer)) and k >= 1):
            raise InputError(f"rollouts per plant must be an integer >= 1, got {k!r}")
        p = plant.pose.shape[0]
        if ctrl.pose.shape[0] != p * k:
            raise InputError(f"controller batch must be plants x rollouts = {p} x {k}, got {ctrl.pose.shape[0]}")
        self.k = int(k)
        node_map = node_map or NodeMap.identity(plant)
        dev = ctrl.pose.device
        self.cols = {}
        for f in fields(ctrl):
            c = np.asarray(node_map.cols[f.name], dtype=np.int32)
            w_c = flat_view(getattr(ctrl, f.name)).shape[1]
            w_p = flat_view(getattr(plant, f.name)).shape[1]
            if c.shape != (w_c,) or c.max(initial=-1) >= w_p:
                raise InputError(f"column map of State.{f.name} does not fit the models")
            self.cols[f.name] = wp.array(c, dtype=int, device=dev)

    def __call__(self, plant: State, ctrl: State) -> None:
        for f in fields(ctrl):
            src, dst = flat_view(getattr(plant, f.name)), flat_view(getattr(ctrl, f.name))
            kern = gather_rows_f64 if src.dtype == wp.float64 else gather_rows_i32
            wp.launch(kern, dim=dst.shape, inputs=[self.k, self.cols[f.name], src], outputs=[dst], device=dst.device)
