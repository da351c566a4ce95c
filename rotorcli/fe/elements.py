"""Element matrices of the Nelson-McVaugh Euler-Bernoulli rotor element (thesis Appendix A).

Degrees of freedom per node are [x, y, theta, phi] (eq. A.2); an element has
q = [x1, y1, theta1, phi1, x2, y2, theta2, phi2]. ``phi`` is the slope dx/dz, ``theta`` the
slope -dy/dz, so that the x-z and y-z planes carry the same Hermite matrices with the sign of
the rotational terms flipped in y-z. The equation of motion is m q'' - Omega g q' + k q = f
(eq. A.1). Rotary inertia and shear are not included, as in the thesis.
"""

from __future__ import annotations

import numpy as np

DOF_NAMES = ("x", "y", "theta", "phi")


def section_properties(od: float, id_: float) -> tuple[float, float]:
    """(area A m^2, second moment of area I m^4) of a tube of outer/inner diameter od, id_ m."""
    area = np.pi / 4 * (od**2 - id_**2)
    inertia = np.pi / 64 * (od**4 - id_**4)
    return float(area), float(inertia)


def mass_matrix(mu: float, l: float) -> np.ndarray:
    """Consistent translational mass matrix (A.3), 8x8, kg. ``mu`` kg/m, ``l`` m."""
    m = np.array([
        [156, 0, 0, 22 * l, 54, 0, 0, -13 * l],
        [0, 156, -22 * l, 0, 0, 54, 13 * l, 0],
        [0, -22 * l, 4 * l**2, 0, 0, -13 * l, -3 * l**2, 0],
        [22 * l, 0, 0, 4 * l**2, 13 * l, 0, 0, -3 * l**2],
        [54, 0, 0, 13 * l, 156, 0, 0, -22 * l],
        [0, 54, -13 * l, 0, 0, 156, 22 * l, 0],
        [0, 13 * l, -3 * l**2, 0, 0, 22 * l, 4 * l**2, 0],
        [-13 * l, 0, 0, -3 * l**2, -22 * l, 0, 0, 4 * l**2],
    ], dtype=float)
    return mu * l / 420.0 * m


def stiffness_matrix(E: float, I: float, l: float) -> np.ndarray:
    """Bending stiffness matrix (A.4), 8x8, N/m. ``E`` Pa, ``I`` m^4, ``l`` m."""
    k = np.array([
        [12, 0, 0, 6 * l, -12, 0, 0, 6 * l],
        [0, 12, -6 * l, 0, 0, -12, -6 * l, 0],
        [0, -6 * l, 4 * l**2, 0, 0, 6 * l, 2 * l**2, 0],
        [6 * l, 0, 0, 4 * l**2, -6 * l, 0, 0, 2 * l**2],
        [-12, 0, 0, -6 * l, 12, 0, 0, -6 * l],
        [0, -12, 6 * l, 0, 0, 12, 6 * l, 0],
        [0, -6 * l, 2 * l**2, 0, 0, 6 * l, 4 * l**2, 0],
        [6 * l, 0, 0, 2 * l**2, -6 * l, 0, 0, 4 * l**2],
    ], dtype=float)
    return E * I / l**3 * k


def gyroscopic_matrix(mu: float, l: float, od: float, id_: float) -> np.ndarray:
    """Gyroscopic matrix (A.5), 8x8, skew-symmetric, kg m^2/m-scaled so that -Omega g q'.

    ``mu`` kg/m, ``l`` m, ``od``/``id_`` outer and inner diameter m (d2, d1 of A.5).
    """
    g = np.array([
        [0, -36, 3 * l, 0, 0, 36, 3 * l, 0],
        [36, 0, 0, 3 * l, -36, 0, 0, 3 * l],
        [-3 * l, 0, 0, -4 * l**2, 3 * l, 0, 0, l**2],
        [0, -3 * l, 4 * l**2, 0, 0, 3 * l, -(l**2), 0],
        [0, 36, -3 * l, 0, 0, -36, -3 * l, 0],
        [-36, 0, 0, -3 * l, 36, 0, 0, -3 * l],
        [-3 * l, 0, 0, l**2, 3 * l, 0, 0, -4 * l**2],
        [0, -3 * l, -(l**2), 0, 0, 3 * l, 4 * l**2, 0],
    ], dtype=float)
    return mu * (id_**2 + od**2) / (240.0 * l) * g


def disc_matrices(mass: float, Id: float, Ip: float) -> tuple[np.ndarray, np.ndarray]:
    """(m_d, g_d), 4x4 each, of a rigid disc at a node (eq. 3.16)."""
    md = np.diag([mass, mass, Id, Id])
    gd = np.zeros((4, 4))
    gd[2, 3] = -Ip
    gd[3, 2] = Ip
    return md, gd
