"""Cross-sections and materials: sectional 6x6 stiffness and mass per unit length.

Ordering [axial, shear-2, shear-3, torsion, bend-2, bend-3] (formulation Sec. 0); beam axis = local x.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexwarp.errors import InputError


def _positive(field, value):
    if not (isinstance(value, (int, float, np.floating, np.integer)) and math.isfinite(value) and value > 0):
        raise InputError(f"{field} must be a positive finite number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Material:
    """Isotropic linear-elastic material.

    E: Young's modulus [Pa]; nu: Poisson's ratio [-]; rho: density [kg/m^3]; G: shear modulus [Pa]
    (default E / (2 (1 + nu))).
    """

    E: float
    nu: float
    rho: float
    G: float | None = None

    def __post_init__(self):
        _positive("material.E", self.E)
        _positive("material.rho", self.rho)
        if not (-1.0 < self.nu < 0.5):
            raise InputError(f"material.nu must lie in (-1, 0.5), got {self.nu!r}")
        if self.G is not None:
            _positive("material.G", self.G)

    @property
    def shear_modulus(self) -> float:
        return self.G if self.G is not None else self.E / (2.0 * (1.0 + self.nu))


ALUMINIUM_6061 = Material(E=68.9e9, nu=0.33, rho=2700.0)
STEEL = Material(E=207e9, nu=0.3, rho=7800.0)

MATERIALS = {"aluminium_6061": ALUMINIUM_6061, "aluminum_6061": ALUMINIUM_6061, "steel": STEEL}


@dataclass(frozen=True)
class Section:
    """Geometric section: area A [m^2], second moments I2 (about local y), I3 (about local z) [m^4],
    torsion constant J [m^4], shear coefficients k2, k3 [-]. Optionally a user 6x6 stiffness/mass
    (then the geometric values are ignored)."""

    A: float
    I2: float
    I3: float
    J: float
    k2: float = 5.0 / 6.0
    k3: float = 5.0 / 6.0
    kind: str = "custom"
    user_stiffness: np.ndarray | None = None
    user_mass: np.ndarray | None = None

    @staticmethod
    def circle(d: float, nu: float = 0.3) -> "Section":
        d = _positive("section.d", d)
        r = d / 2
        i = math.pi * r**4 / 4
        k = 6 * (1 + nu) / (7 + 6 * nu)
        return Section(math.pi * r * r, i, i, 2 * i, k, k, "circle")

    @staticmethod
    def tube(d_outer: float, d_inner: float, nu: float = 0.3) -> "Section":
        """Hollow circle; shear coefficient of Cowper for a thin-walled tube, 2(1+nu)/(4+3nu)."""
        de = _positive("section.d_outer", d_outer)
        di = float(d_inner)
        if not (math.isfinite(di) and 0 <= di < de):
            raise InputError(f"section.d_inner must satisfy 0 <= d_inner < d_outer = {de}, got {d_inner!r}")
        a = math.pi * (de**2 - di**2) / 4
        i = math.pi * (de**4 - di**4) / 64
        k = 2 * (1 + nu) / (4 + 3 * nu)
        return Section(a, i, i, 2 * i, k, k, "tube")

    @staticmethod
    def rectangle(width: float, height: float, nu: float = 0.3) -> "Section":
        """width along local y, height along local z; St-Venant torsion constant (series)."""
        b = _positive("section.width", width)
        h = _positive("section.height", height)
        a, t = max(b, h), min(b, h)
        j = a * t**3 * (1 / 3 - 0.21 * t / a * (1 - t**4 / (12 * a**4)))
        k = 10 * (1 + nu) / (12 + 11 * nu)
        return Section(b * h, b * h**3 / 12, h * b**3 / 12, j, k, k, "rectangle")

    @staticmethod
    def user(stiffness, mass) -> "Section":
        """User 6x6 sectional stiffness [N, N m^2] and mass per length [kg/m, kg m] matrices."""
        k = np.asarray(stiffness, dtype=np.float64)
        m = np.asarray(mass, dtype=np.float64)
        for name, x in (("section.stiffness", k), ("section.mass", m)):
            if x.shape != (6, 6) or not np.all(np.isfinite(x)):
                raise InputError(f"{name} must be a finite 6x6 matrix, got shape {x.shape}")
            if np.any(np.linalg.eigvalsh(0.5 * (x + x.T)) <= 0):
                raise InputError(f"{name} must be symmetric positive definite")
        return Section(0.0, 0.0, 0.0, 0.0, kind="user", user_stiffness=k, user_mass=m)

    def stiffness(self, mat: Material | None) -> np.ndarray:
        """K = diag(EA, k2 G A, k3 G A, G J, E I2, E I3)."""
        if self.user_stiffness is not None:
            return self.user_stiffness.copy()
        e, g = mat.E, mat.shear_modulus
        return np.diag([e * self.A, self.k2 * g * self.A, self.k3 * g * self.A, g * self.J, e * self.I2, e * self.I3])

    def mass(self, mat: Material | None) -> np.ndarray:
        """M_cs = diag(rho A, rho A, rho A, rho (I2 + I3), rho I2, rho I3)."""
        if self.user_mass is not None:
            return self.user_mass.copy()
        r = mat.rho
        return np.diag([r * self.A, r * self.A, r * self.A, r * (self.I2 + self.I3), r * self.I2, r * self.I3])


# ---- contact (issue 13): the radius a beam's contact sweeps (formulation Sec. 13.5) ----
def outer_radius(section: Section) -> float | None:
    """Radius [m] of the smallest circle about the beam axis that holds the section: a circle's or tube's outer
    radius, half a rectangle's diagonal; None for a user section (give the contact radius explicitly)."""
    a = section.A
    if section.kind == "circle":
        return math.sqrt(a / math.pi)
    if section.kind == "tube":  # I = A (d_o^2 + d_i^2) / 16, A = pi (d_o^2 - d_i^2) / 4
        return 0.5 * math.sqrt(0.5 * (16.0 * section.I2 / a + 4.0 * a / math.pi))
    if section.kind == "rectangle":  # I2 = b h^3 / 12, I3 = h b^3 / 12
        return 0.5 * math.sqrt(12.0 * (section.I2 + section.I3) / a)
    return None
