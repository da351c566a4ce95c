"""The kernel's recorded projections (simulate ``record_rows``): what a run-down records
instead of the whole modal state."""

from __future__ import annotations

import numpy as np
import pytest

from rotorcli.sim.engine import Sensors, make_plant, simulate


@pytest.fixture(scope="module")
def plant(thesis_rig):
    """The nominal thesis rig's engine plant (conftest's session-built model)."""
    return make_plant(thesis_rig[1])


def test_recorded_rows_are_the_rows_times_the_modal_state(plant):
    """Through a touchdown and the cut it triggers: rows recorded by the kernel equal
    rows @ eta of the recorded modal state (to round-off: the kernel sums in its own mode
    order), are cut to the records' length, and leave every other record bit-for-bit as it
    was without them."""
    dt = 1e-4
    n = 20_000
    t = np.arange(n + 1) * dt
    sweep = 42.0 + 2.0 * t  # through the 43.4 Hz critical

    def coast(t_c):
        k = int(np.floor(t_c / dt))
        out = sweep[:k + 1 + 2_000].copy()
        out[k + 1:] = sweep[k] - 5.0 * (t[k + 1:k + 1 + 2_000] - t[k])
        return out

    kw = dict(speed_hz=sweep, unbalance=[("R5", 0.004 * 0.04, 0.0)], record_rate_hz=2000.0,
              seed=3, sensors=Sensors(internal_noise_m=1e-7), cut=coast)
    rows = np.vstack([plant.Pb, plant.Pe])
    both = simulate(plant, n * dt, record_state=True, record_rows=rows, **kw)
    only = simulate(plant, n * dt, record_rows=rows, **kw)
    plain = simulate(plant, n * dt, **kw)
    assert "cut_time_s" in both.info and both.touchdown  # the rows went through a cut
    assert only.eta is None and plain.rows is None
    assert both.rows.shape == (len(both.time), rows.shape[0])
    want = both.eta @ rows.T
    scale = np.sqrt(np.mean(want ** 2, axis=0))
    assert np.all(scale > 0)
    assert np.max(np.abs(both.rows - want) / scale) < 1e-12
    np.testing.assert_array_equal(only.rows, both.rows)
    for name in ("internal", "external", "current", "speed_hz"):
        np.testing.assert_array_equal(getattr(only, name), getattr(plain, name), err_msg=name)
    for k in plain.contacts:
        np.testing.assert_array_equal(only.contacts[k], plain.contacts[k], err_msg=k)


def test_band_of_is_the_block_diagonal_product():
    """kernel.band_of's diagonals times x (the kernel's loop, kernel._band_sub) give the
    block-diagonal part of M times x: blocks of 1 to 8 (the thesis rig's 4 and 6, the
    overhung rig's 8), each band padded to the next of kernel.BAND_WIDTHS with zero
    diagonals; entries outside the blocks are not read; larger blocks are left to the
    block-by-block product."""
    from rotorcli.sim.kernel import BAND_PAD, BAND_WIDTHS, _band_sub, band_of

    rng = np.random.default_rng(1)
    cases = {1: [0, 1, 3, 4, 6], 3: [0, 3, 4, 7], 5: [0, 6, 10, 11, 14, 20],
             7: [0, 8, 10, 12]}  # the half-width W each must take (largest block 2, 3, 6, 8)
    for W, blk in cases.items():
        blk = np.array(blk, dtype=np.int64)
        n = int(blk[-1])
        M = rng.standard_normal((n, n))
        x = rng.standard_normal(n)
        acc = rng.standard_normal(n)
        want = acc.copy()
        for b0, b1 in zip(blk[:-1], blk[1:], strict=True):
            want[b0:b1] -= M[b0:b1, b0:b1] @ x[b0:b1]
        B = band_of(M, blk)
        assert W in BAND_WIDTHS and B.shape == (2 * W + 1, n) and B.flags["C_CONTIGUOUS"]
        w = int(np.diff(blk).max()) - 1  # the rows beyond the largest block's are zeros
        assert not np.any(B[2 * w + 1:])
        xp = np.zeros(n + 2 * BAND_PAD)
        xp[BAND_PAD:BAND_PAD + n] = x
        got = acc.copy()
        _band_sub(got, B, xp, W)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)
    assert band_of(M, blk, max_block=6).shape == (0, n)  # a block of 8: multiplied as blocks
    assert band_of(np.eye(9), np.array([0, 9]), max_block=20).shape == (0, 9)  # beyond 8
