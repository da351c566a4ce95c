"""Element matrices of Appendix A, checked against their definition from shape functions.

Each matrix is rebuilt here independently, by Gauss quadrature of the Hermite shape
functions of eq. 3.3 in both planes (x with phi = dx/dz, y with theta = -dy/dz), so a
transcription error in any entry of eq. A.3-A.5 fails a test.
"""

from __future__ import annotations

import numpy as np
import pytest

from rotorcli.fe.elements import (
    disc_matrices,
    gyroscopic_matrix,
    mass_matrix,
    section_properties,
    stiffness_matrix,
)

L = 0.37
MU = 12.3
E, I = 2.1e11, 3.1e-7
OD, ID = 0.09, 0.08


def hermite(z: float, l: float):
    """n1..n4 of eq. 3.3 and their first and second derivatives."""
    n = np.array([(2 * z**3 - 3 * l * z**2 + l**3), (l * z**3 - 2 * l**2 * z**2 + l**3 * z),
                  (-2 * z**3 + 3 * l * z**2), (l * z**3 - l**2 * z**2)]) / l**3
    d1 = np.array([(6 * z**2 - 6 * l * z), (3 * l * z**2 - 4 * l**2 * z + l**3),
                   (-6 * z**2 + 6 * l * z), (3 * l * z**2 - 2 * l**2 * z)]) / l**3
    d2 = np.array([(12 * z - 6 * l), (6 * l * z - 4 * l**2), (-12 * z + 6 * l),
                   (6 * l * z - 2 * l**2)]) / l**3
    return n, d1, d2


def field_rows(z: float, l: float):
    """Rows (1x8) giving x, y, phi = dx/dz, theta = -dy/dz and curvatures at z."""
    n, d1, d2 = hermite(z, l)
    x, y, phi, theta, xc, yc = (np.zeros(8) for _ in range(6))
    # q = [x1, y1, th1, ph1, x2, y2, th2, ph2]; x uses (x, phi), y uses (y, -theta)
    for k, (ix, iph, iy, ith) in enumerate(((0, 3, 1, 2), (4, 7, 5, 6))):
        x[ix], x[iph] = n[2 * k], n[2 * k + 1]
        phi[ix], phi[iph] = d1[2 * k], d1[2 * k + 1]
        xc[ix], xc[iph] = d2[2 * k], d2[2 * k + 1]
        y[iy], y[ith] = n[2 * k], -n[2 * k + 1]
        theta[iy], theta[ith] = -d1[2 * k], d1[2 * k + 1]
        yc[iy], yc[ith] = d2[2 * k], -d2[2 * k + 1]
    return x, y, phi, theta, xc, yc


def quad(fun, l: float) -> np.ndarray:
    pts, wts = np.polynomial.legendre.leggauss(8)
    z = (pts + 1) * l / 2
    return sum(w * fun(zz) for zz, w in zip(z, wts, strict=True)) * l / 2


def test_mass_matrix_is_galerkin_of_shape_functions():
    """eq. 3.9-3.11, A.3: m = mu * int N^T N dz in both planes."""
    def integrand(z):
        x, y, *_ = field_rows(z, L)
        return np.outer(x, x) + np.outer(y, y)

    np.testing.assert_allclose(mass_matrix(MU, L), MU * quad(integrand, L), rtol=1e-12,
                               atol=1e-12)


def test_stiffness_matrix_is_bending_energy():
    """eq. 3.5, A.4: k = EI * int N''^T N'' dz in both planes."""
    def integrand(z):
        *_, xc, yc = field_rows(z, L)
        return np.outer(xc, xc) + np.outer(yc, yc)

    np.testing.assert_allclose(stiffness_matrix(E, I, L), E * I * quad(integrand, L),
                               rtol=1e-10, atol=1e-3)


def test_gyroscopic_matrix_is_consistent_with_the_disc_matrix():
    """A.5 equals i_p * int (S_phi^T S_theta - S_theta^T S_phi) dz with i_p = mu (d1^2+d2^2)/8,
    the same form as a disc's g_d of eq. 3.16 spread along the element."""
    ip = MU * (OD**2 + ID**2) / 8

    def integrand(z):
        _, _, phi, theta, *_ = field_rows(z, L)
        return np.outer(phi, theta) - np.outer(theta, phi)

    np.testing.assert_allclose(gyroscopic_matrix(MU, L, OD, ID), ip * quad(integrand, L),
                               rtol=1e-12, atol=1e-14)
    _, gd = disc_matrices(1.0, 0.2, 0.4)
    # disc: theta row couples to phi with -Ip, like the element's theta1-phi1 entry
    assert gd[2, 3] < 0 and gyroscopic_matrix(MU, L, OD, ID)[2, 3] < 0


def test_symmetry_definiteness_and_rigid_modes():
    m = mass_matrix(MU, L)
    k = stiffness_matrix(E, I, L)
    g = gyroscopic_matrix(MU, L, OD, ID)
    np.testing.assert_allclose(m, m.T, atol=0)
    np.testing.assert_allclose(k, k.T, atol=0)
    np.testing.assert_allclose(g, -g.T, atol=0)
    assert np.linalg.eigvalsh(m).min() > 0
    ev = np.linalg.eigvalsh(k)
    # a free element has 4 rigid-body motions: 2 translations and 2 rotations
    assert np.sum(np.abs(ev) < 1e-9 * ev.max()) == 4
    assert ev.min() > -1e-9 * ev.max()


def test_section_properties_of_a_tube():
    a, i = section_properties(0.3, 0.25)
    assert a == pytest.approx(np.pi / 4 * (0.3**2 - 0.25**2))
    assert i == pytest.approx(np.pi / 64 * (0.3**4 - 0.25**4))
