"""The kernel's RK4 against a plain dense RK4 of the same equations: the diagonal layout of
D = Cr - Omega Gr (kernel.band_of) and the bearing-axis projections carried through the RK4
stages by linearity must give the same trajectory to round-off."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rotorcli.sim.engine import (
    Bearings,
    Touchdown,
    drop_roundoff,
    make_plant,
    mode_blocks,
    simulate,
)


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


def _coupled(plant, blocks):
    """The plant with its modal damping and gyroscopic matrices cut to other blocks, to give
    the kernel's diagonal product each of its widths: 'rig' as it is (blocks of 4 and 6:
    half-width 5), 'none' diagonal Cr and no Gr (1), 'four' Cr on the rig's blocks of 4 only
    (3), 'eight' the rig's plus a weak damping coupling of two blocks of 4 into one of 8 (7)."""
    b = plant.basis
    if blocks == "rig":
        return plant
    perm, blk = mode_blocks(*(drop_roundoff(x) for x in (b.Kr, b.Cr, b.Gr)))
    label = np.empty(plant.r, dtype=int)
    label[perm] = np.repeat(np.arange(len(blk) - 1), np.diff(blk))
    size = np.diff(blk)[label]
    same = label[:, None] == label[None, :]
    Cr, Gr = b.Cr.copy(), b.Gr.copy()
    if blocks == "none":
        Cr, Gr = np.diag(np.diag(Cr)), np.zeros_like(Gr)
    elif blocks == "four":
        Cr = np.where(same & (size[:, None] == 4), Cr, np.diag(np.diag(Cr)))
        Gr = np.zeros_like(Gr)
    else:
        four = np.flatnonzero(np.diff(blk) == 4)[:2]
        i, j = perm[blk[four[0]]], perm[blk[four[1]]]
        Cr[i, j] = Cr[j, i] = 0.1 * np.sqrt(Cr[i, i] * Cr[j, j])
    return dataclasses.replace(plant, basis=dataclasses.replace(b, Cr=Cr, Gr=Gr))


@pytest.mark.parametrize(("max_block", "blocks"), [(8, "rig"), (1, "rig"), (8, "none"),
                                                   (8, "four"), (8, "eight")])
def test_kernel_rk4_is_the_dense_rk4(plant, max_block, blocks, monkeypatch):
    """Linearised bearings (negative stiffness kn and loss damping on the bearing axes, no
    controller: the structure holds the rotor, 20 ms of free response), spinning at 120 Hz
    (gyroscopic coupling inside the modes' blocks of 4 and 6), from a static deflection of
    every mode: the kernel's modal state equals the dense RK4's at every record to 1e-9 of
    its size, with D multiplied by diagonals (blocks up to 8: each band width the kernel
    has, :func:`_coupled`) or block by block."""
    from rotorcli.sim import kernel

    monkeypatch.setattr(kernel, "BAND_MAX_BLOCK", max_block)
    plant = _coupled(plant, blocks)
    b = plant.basis
    sizes = np.diff(mode_blocks(*(drop_roundoff(x) for x in (b.Kr, b.Cr, b.Gr)))[1])
    want_w = {"rig": 5, "none": 1, "four": 3, "eight": 7}[blocks]
    assert min(x for x in kernel.BAND_WIDTHS if x >= sizes.max() - 1) == want_w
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
