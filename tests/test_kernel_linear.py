"""The kernel's RK4 against a plain dense RK4 of the same equations: the diagonal layout of
D = Cr - Omega Gr (kernel.band_of) and the bearing-axis projections carried through the RK4
stages by linearity must give the same trajectory to round-off."""

from __future__ import annotations

import numpy as np
import pytest

from rotorcli.sim.engine import Bearings, Touchdown, drop_roundoff, make_plant, simulate


@pytest.fixture(scope="module")
def plant(thesis_rig):
    """The nominal thesis rig's engine plant (conftest's session-built model)."""
    return make_plant(thesis_rig[1])


def _dense_rk4(plant, speed_hz, kn, cb, eta, deta, h, n):
    """n RK4 steps of eta'' = -Kr eta - D eta' + Pb^T (kn Pb eta - cb Pb eta'), all (r, r)
    dense in the basis's mode order."""
    b = plant.basis
    Kr, Cr, Gr = (drop_roundoff(x) for x in (b.Kr, b.Cr, b.Gr))
    Pb = plant.Pb
    K = Kr - Pb.T @ (kn[:, None] * Pb)
    D = Cr - 2 * np.pi * speed_hz * Gr + Pb.T @ (cb[:, None] * Pb)

    def f(x, v):
        return v, -K @ x - D @ v

    out = [eta.copy()]
    for _ in range(n):
        k1x, k1v = f(eta, deta)
        k2x, k2v = f(eta + 0.5 * h * k1x, deta + 0.5 * h * k1v)
        k3x, k3v = f(eta + 0.5 * h * k2x, deta + 0.5 * h * k2v)
        k4x, k4v = f(eta + h * k3x, deta + h * k3v)
        eta = eta + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        deta = deta + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        out.append(eta.copy())
    return np.array(out)


@pytest.mark.parametrize("max_block", [8, 1])
def test_kernel_rk4_is_the_dense_rk4(plant, max_block, monkeypatch):
    """Linearised bearings (negative stiffness kn and loss damping on the bearing axes, no
    controller: the structure holds the rotor, 20 ms of free response), spinning at 120 Hz
    (gyroscopic coupling inside the modes' blocks of 4 and 6), from a static deflection of
    every mode: the kernel's modal state equals the dense RK4's at every record to 1e-9 of
    its size, with D multiplied by diagonals (blocks up to 8) or block by block."""
    from rotorcli.sim import kernel

    monkeypatch.setattr(kernel, "BAND_MAX_BLOCK", max_block)
    model = plant.model
    a = plant.Pb.shape[0]
    bias = np.full(a, 2.5)
    closs = np.full(a, 40.0)
    kn = model.bearing_constant * bias**2 / model.gap**3
    rng = np.random.default_rng(5)
    q0 = plant.basis.phi @ (rng.standard_normal(plant.r) * 1e-6)
    n = 200  # control periods of 1e-4 s
    res = simulate(plant, n * 1e-4, speed_hz=120.0, q0=q0, record_state=True,
                   bearings=Bearings(law="linear", bias_a=bias, loss_damping=closs),
                   touchdown=Touchdown(enabled=False))
    h = res.step_s
    ref = _dense_rk4(plant, 120.0, kn, closs * bias**2, plant.modal(q0), np.zeros(plant.r),
                     h, n * res.substeps)[::res.substeps][:len(res.time)]
    scale = np.max(np.abs(ref), axis=0)
    assert np.max(np.abs(ref[-1] - ref[0])) > 0.5 * np.max(np.abs(ref[0]))  # it moved
    assert np.max(np.abs(res.eta - ref) / scale) < 1e-9
