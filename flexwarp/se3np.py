"""NumPy SE(3) helpers for scene building and host-side checks (same conventions as kernels.lie)."""
import numpy as np


def skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def make(r, p):
    h = np.eye(4)
    h[:3, :3] = r
    h[:3, 3] = p
    return h


def inv(h):
    r = h[:3, :3].T
    return make(r, -r @ h[:3, 3])


def so3_exp(w):
    phi = np.linalg.norm(w)
    k = skew(w)
    if phi < 1e-8:
        return np.eye(3) + k + 0.5 * k @ k
    return np.eye(3) + np.sin(phi) / phi * k + (1 - np.cos(phi)) / phi**2 * k @ k


def so3_tan(w):
    phi = np.linalg.norm(w)
    k = skew(w)
    if phi < 1e-4:
        return np.eye(3) - 0.5 * k + k @ k / 6.0
    return np.eye(3) - (1 - np.cos(phi)) / phi**2 * k + (phi - np.sin(phi)) / phi**3 * k @ k


def so3_log(r):
    c = np.clip((np.trace(r) - 1) / 2, -1, 1)
    s = 0.5 * np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    phi = np.arctan2(np.linalg.norm(s), c)
    if phi < 1e-8:
        return s
    if phi < 1.5:
        return phi / np.linalg.norm(s) * s
    sym = 0.5 * (r + r.T)
    k = int(np.argmax(np.diag(sym)))
    col = sym[:, k].copy()
    col[k] -= c
    axis = col / np.linalg.norm(col)
    if axis @ s < 0:
        axis = -axis
    return phi * axis


def exp(x):
    x = np.asarray(x, dtype=np.float64)
    return make(so3_exp(x[3:]), so3_tan(x[3:]).T @ x[:3])


def log(h):
    w = so3_log(h[:3, :3])
    return np.concatenate([np.linalg.solve(so3_tan(w).T, h[:3, 3]), w])


def rot_z(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
