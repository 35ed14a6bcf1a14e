"""Independent NumPy SE(3) matrices for the tests (conventions of formulation Sec. 1: twist [U; W])."""
import numpy as np


def skew(a):
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def tilde(x):
    m = np.zeros((4, 4))
    m[:3, :3] = skew(x[3:])
    m[:3, 3] = x[:3]
    return m


def hat(x):
    m = np.zeros((6, 6))
    m[:3, :3] = skew(x[3:])
    m[:3, 3:] = skew(x[:3])
    m[3:, 3:] = skew(x[3:])
    return m
