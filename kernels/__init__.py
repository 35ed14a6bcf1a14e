"""Warp kernels of flexwarp (imported as ``flexwarp.kernels``); they import nothing from flexwarp above them.

One file, one job:
  codes               integer codes (joint types, drive kinds, status) shared with the Python layer
  lie                 SE(3)/SO(3) operators (Sec. 1)
  arrays              read/add 6-vectors in flat arrays
  beam_element        elastic beam element: residual and stiffness blocks (Sec. 2.3)
  consistent_inertia  consistent, configuration-dependent beam inertia (Sec. 2.4 c)
  consistent_gravity  consistent gravity load of a beam element (Sec. 2.5)
  beam_inertia_element  element kernel adding both to the element slots
  nodes               node mass, gyroscopic forces, gravity, dead loads; gathers the element slots (Sec. 3)
  tendon_load         tendon loads and tangents added to the element slots (Sec. 11.1, 11.2)
  follower_moment     distributed follower moments lumped into the element slots (Sec. 11.4)
  drive_law           prescribed joint motion q(t) (Sec. 4.4)
  joints              joint constraints, their gradients and the passive coordinates' rows (Sec. 4.2)
  joint_stiffness     the joints' geometric stiffness d(B^T lambda)/dx by differences (Sec. 4.2, 14.7)
  joint_charts        re-charting of planar and spherical joint coordinates past pi (Sec. 4.2)
  linear_solvers      structured elimination and dense LU of the Newton system
  block_jacobians     step-derivative blocks J_w, E_cfg from the assembled blocks; block products (derivatives)
  block_solve         structured elimination factored once, many right-hand sides, transpose, refinement
  generalized_alpha   step kernels of the Lie-group generalized-alpha method (Sec. 5.2)
  statics             static Newton update and held coordinates
  contact             penalty contact with static obstacles, friction, their tangents (Sec. 13)
  rigid_tree_step     joint-coordinate step of rigid trees: RNEA, CRBA, Newton in one kernel (Sec. 15)

Every assembly kernel covers the whole batch: dim = (items, batch), so that neighbouring threads are instances.
The iteration matrix is stored by blocks, batch-last: node diagonal blocks `diag` (nn, B) 6x6, element
off-diagonal blocks `offd` (2 ne, B) 6x6 ([2e] = rows A cols B, [2e + 1] = rows B cols A), the node/border
couplings `cpl_col` (node rows x border column z) and `cpl_row` (border row z x node columns), (nn, nz, B) vec6,
and the dense border `border` (nz, nz, B) over the passive joint coordinates and the multipliers (border index
z = global index - 6 nn). Dynamic rows are multiplied by the scale s = beta h^2 (formulation Sec. 4.3, D_L);
multiplier columns are in scaled units y = s dlambda (D_R), so the constraint blocks B^T appear unscaled.
Per-instance parameters have a leading dimension of 1 or batch and are read at [b % shape[0]].

Coefficients passed to the assembly kernels (host-computed, Sec. 5.1):
  res_scale  s multiplying the dynamic residual rows
  k_scale    multiplier of stiffness blocks K T   (s in dynamics, 1 in statics, 0 at initialisation)
  m_scale    multiplier of mass blocks M          (s beta', 1 at initialisation, 0 in statics)
  c_scale    multiplier of velocity tangents C_T  (s gamma', 0 at initialisation and in statics)
"""
