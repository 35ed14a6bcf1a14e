"""The Newton system of a step: assembly of the residual and the block iteration matrix from the element, node
and joint kernels, its dense form (reference path and tests), and its solve S x = -r (formulation Sec. 4.3, 5.2)."""
from __future__ import annotations

import numpy as np
import warp as wp

from flexwarp import contact
from flexwarp.errors import InputError
from flexwarp.kernels import (
    beam_element,
    beam_inertia_element,
    beam_inertia_mass,
    follower_moment,
    joints,
    linear_solvers,
    nodes,
    tendon_load,
)
from flexwarp.kernels.lie import mat66d, vec6d
from flexwarp.model import Model, State
from flexwarp.solver.elimination import elimination_plan
from flexwarp.solver.workspace import Workspace, block_array, zero

# issue 16: element-kernel variants, chosen by ws.element_kernel (GeneralizedAlpha and bench/gpu_round2.py set it)
ELEMENT_KERNELS = {"default": beam_element.beam_elements, "columns": beam_element.beam_elements_cols}
# issue 16 item 6: consistent-inertia tangents, chosen by ws.inertia_tangent (GeneralizedAlpha sets it)
INERTIA_KERNELS = {"exact": beam_inertia_element.beam_inertia_consistent,
                   "mass_gyro": beam_inertia_mass.beam_inertia_mass_gyro}


def assemble(model: Model, ws: Workspace, state: State, pose, tan, q, v, vdot, lam, res_scale, k_scale, m_scale,
             c_scale, time_offset=0.0, acc_level=0, fd_eps=2e-4):
    """Residual (dynamic rows times res_scale) and block iteration matrix of every active instance; the
    coefficients are described in flexwarp.kernels."""
    dev = model.device
    b = model.batch
    f = wp.float64
    # diag, offd and the element slots are overwritten by the kernels; the couplings and border are sparse
    for arr in (ws.resid, ws.cpl_col, ws.cpl_row, ws.border):
        zero(arr)
    g = wp.vec3d(*model.gravity)
    if model.n_elem:
        wp.launch(ELEMENT_KERNELS[ws.element_kernel], dim=(model.n_elem, b),
                  inputs=[model.elem_node, model.elem_length, model.elem_d0, model.elem_stiffness, model.rest_start,
                          model.rest_input, model.rest_comp, int(model.n_strain_input > 0), ws.active, pose, tan,
                          state.strain_input, state.load_factor, f(res_scale), f(k_scale)],
                  outputs=[ws.eres, ws.ediag, ws.offd], device=dev)
        if model.n_tendon_elem:  # tendons (issue 13, formulation Sec. 11)
            wp.launch(tendon_load.tendon_elements, dim=(model.n_tendon_elem, b),
                      inputs=[model.elem_node, model.tendon_elem, model.tendon_seg_start, model.tendon_seg_tendon,
                              model.tendon_seg_offset, ws.active, pose, tan, state.tendon_tension, state.load_factor,
                              f(res_scale), f(k_scale)],
                      outputs=[ws.eres, ws.ediag, ws.offd], device=dev)
        if model.n_moment_elem:  # distributed follower moments (formulation Sec. 11.4)
            wp.launch(follower_moment.follower_moments, dim=(model.n_moment_elem, b),
                      inputs=[model.elem_length, model.moment_elem, model.moment_start, model.moment_input,
                              model.moment_comp, ws.active, state.moment_input, state.load_factor, f(res_scale)],
                      outputs=[ws.eres], device=dev)
        if model.inertia == "consistent" and ws.inertia_tangent == "exact":
            wp.launch(INERTIA_KERNELS["exact"], dim=(model.n_elem, b),
                      inputs=[model.elem_node, model.elem_length, model.elem_mass, g, ws.active, pose, tan, v, vdot,
                              f(res_scale), f(k_scale), f(m_scale), f(c_scale)],
                      outputs=[ws.eres, ws.ediag, ws.offd], device=dev)
        elif model.inertia == "consistent":  # issue 16 item 6: SolverOptions.inertia_tangent = "mass_gyro"
            if ws.inertia_cache is None:  # the tangent kept from a step's first iteration
                ws.inertia_cache = block_array((4 * model.n_elem, b), mat66d, dev)
            wp.launch(INERTIA_KERNELS[ws.inertia_tangent], dim=(model.n_elem, b),
                      inputs=[model.elem_node, model.elem_length, model.elem_mass, g, ws.active, pose, tan, v, vdot,
                              ws.iters, f(res_scale), f(k_scale), f(m_scale), f(c_scale)],
                      outputs=[ws.eres, ws.ediag, ws.offd, ws.inertia_cache], device=dev)
    if model.contact is not None:  # contact (issue 13): line contacts into the element slots
        contact.assemble_elements(model, ws, pose, tan, v, res_scale, k_scale, c_scale)
    wp.launch(nodes.nodes, dim=(model.n_node, b),
              inputs=[model.node_mass, model.node_load, ws.node_nslot, ws.node_slot, g, ws.active, ws.eres, ws.ediag,
                      pose, tan, v, vdot, state.load_factor,
                      f(res_scale), f(k_scale), f(m_scale), f(c_scale)],
              outputs=[ws.resid, ws.diag], device=dev)
    if model.contact is not None:  # contact (issue 13): node and body spheres into the node rows
        contact.assemble_nodes(model, ws, pose, tan, v, res_scale, k_scale, c_scale)
    if model.n_joint:
        wp.launch(joints.joints, dim=(model.n_joint, b),
                  inputs=[model.joint_parent, model.joint_child, model.joint_ncoord, model.joint_coord_adr,
                          model.joint_drive, model.joint_frame_parent, model.joint_frame_child, model.joint_axes,
                          model.joint_damping, model.joint_stiffness, model.joint_rest, model.drive_params,
                          model.n_node, model.nq, model.n_jcoord, ws.active,
                          pose, tan, q, v, lam, state.time, f(time_offset), state.joint_force, state.drive_target,
                          f(res_scale), f(k_scale), f(c_scale), acc_level, f(fd_eps)],
                  outputs=[ws.resid, ws.cpl_col, ws.cpl_row, ws.border], device=dev)


def dense_matrix(model: Model, ws: Workspace):
    """Scatters the block matrix into ws.mat (B, n, n) (reference path and tests)."""
    if ws.mat is None:
        ws.mat = wp.zeros((model.batch, model.n, model.n), dtype=wp.float64, device=model.device)
    wp.launch(linear_solvers.scatter_dense, dim=(model.batch, model.n),
              inputs=[model.elem_node, model.n_node, model.n_elem, ws.nz, ws.active, ws.diag, ws.offd, ws.cpl_col,
                      ws.cpl_row, ws.border], outputs=[ws.mat], device=model.device)
    return ws.mat


def _prepare_structured(model: Model, ws: Workspace, method: str) -> str:
    """Builds the elimination plan and its scratch arrays once; returns the method to use ("dense" if the beam
    elements form a cycle and the method is "auto")."""
    if method == "dense" or ws.plan is not None:
        return method
    plan = elimination_plan(model)
    if plan is None:
        if method == "structured" or method in linear_solvers.STRUCTURED_VARIANTS:
            raise InputError(f"linear_solver {method!r} needs beam elements without cycles; use 'dense'")
        return "dense"
    dev = model.device
    ws.plan = {k: wp.array(v.astype(np.int32), dtype=int, device=dev) for k, v in plan.items()}
    ws.lmat = block_array((model.n_node, model.batch), mat66d, dev)
    ws.gvec = block_array((model.n_node, model.batch), vec6d, dev)
    ws.gmat = block_array((model.n_node, max(ws.nz, 1), model.batch), vec6d, dev)
    return method


def linear_solve(model: Model, ws: Workspace, method: str = "auto"):
    """Newton step S x = -r of every active instance: structured elimination when the beam graph is a forest
    ("auto"), else (or "dense") the dense LU reference."""
    method = _prepare_structured(model, ws, method)
    if method == "auto" and ws.plan is not None:  # the device's structured variant, if one is set (GeneralizedAlpha)
        method = ws.auto_structured
    if method == "dense" or ws.plan is None:
        mat = dense_matrix(model, ws)
        wp.launch(linear_solvers.dense_solve, dim=model.batch, inputs=[ws.active, ws.resid, mat.transpose((1, 2, 0))],
                  outputs=[ws.sol, ws.status], device=model.device)
        if model.contact is not None:  # contact (issue 13): damped step where friction would reverse a slip
            contact.limit_step(model, ws)
        return
    p = ws.plan
    if method in linear_solvers.STRUCTURED_VARIANTS:  # issue 16: variants of the structured solve
        kernel, block = linear_solvers.STRUCTURED_VARIANTS[method]
        wp.launch(kernel, dim=model.batch, block_dim=block,
                  inputs=[p["order"], p["parent"], p["ip"], p["pi"], p["ncols"], p["cols"], model.n_node, ws.nz,
                          ws.active, ws.resid, ws.diag, ws.offd, ws.cpl_col, ws.cpl_row, ws.border, ws.lmat, ws.gvec,
                          ws.gmat], outputs=[ws.sol, ws.status], device=model.device)
        if model.contact is not None:
            contact.limit_step(model, ws)
        return
    wp.launch(linear_solvers.structured_solve, dim=model.batch,
              inputs=[p["order"], p["parent"], p["ip"], p["pi"], p["ncols"], p["cols"], model.n_node, ws.nz, ws.active,
                      ws.resid,
                      ws.diag, ws.offd, ws.cpl_col, ws.cpl_row, ws.border, ws.lmat, ws.gvec, ws.gmat],
              outputs=[ws.sol, ws.status], device=model.device)
    if model.contact is not None:  # contact (issue 13): damped step where friction would reverse a slip
        contact.limit_step(model, ws)
