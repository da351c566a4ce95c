"""Denominators of per-channel relative errors (rotorcli.normalise): analytic cases."""

from __future__ import annotations

import numpy as np

from rotorcli.normalise import RECORD_FLOOR, TRANSFER_FLOOR, channel_scale, rms, significant


def test_zero_roundoff_and_normal_channels():
    """A 2 x 3 'transfer matrix' of peaks: a direct channel (2), a normal small one (0.5), one
    exactly at the floor, an exact zero and two round-off ones (1e-9 and 1e-7 of the largest).
    The normal ones keep their own size; zero and round-off ones get floor x the largest."""
    f = 1e-3
    sizes = np.array([[2.0, 0.0, 2e-9], [2e-7, 0.5, 2e-3]])
    s = channel_scale(sizes, f)
    assert s.shape == sizes.shape
    assert s[0, 0] == 2.0 and s[1, 1] == 0.5 and s[1, 2] == 2e-3
    assert s[0, 1] == s[0, 2] == s[1, 0] == f * 2.0
    assert significant(sizes, f).tolist() == [[True, False, False], [False, True, True]]
    # errors equal to each channel's own round-off: 100 % by its own size, negligible here
    err = np.array([[0.0, 0.0, 2e-9], [2e-7, 0.0, 0.0]])
    rel = err / s
    assert rel[0, 2] == 2e-9 / 2e-3 and rel[1, 0] == 2e-7 / 2e-3 < 1e-3
    # an error of 10 % of the largest channel on the zero channel: at least 10 %
    assert 0.2 / s[0, 1] >= 0.1
    # 10 % of its own size on the normal small channel reads 10 %, not less
    assert 0.05 / s[1, 1] == 0.1


def test_bounds_of_the_rule_on_random_matrices():
    """err / scale lies between err / own size (the naive figure, where that is not round-off)
    and err / largest size (the error relative to the matrix); it is scale-invariant."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        sizes = np.abs(rng.standard_normal((8, 4))) * 10.0 ** rng.uniform(-12, 0, (8, 4))
        err = np.abs(rng.standard_normal((8, 4))) * sizes.max() * 10.0 ** rng.uniform(-12, 0)
        s = channel_scale(sizes, TRANSFER_FLOOR)
        assert np.all(err / s >= err / sizes.max() * (1 - 1e-15))
        assert np.all(err / s <= err / sizes * (1 + 1e-15))
        assert np.all(err / s <= err / (TRANSFER_FLOOR * sizes.max()) * (1 + 1e-15))
        assert np.allclose(channel_scale(1e-6 * sizes, TRANSFER_FLOOR), 1e-6 * s, rtol=1e-15)


def test_all_zero_reference_and_rms():
    """No channel has a size: the scale is still positive (a zero error reads 0, a nonzero
    one reads huge, never NaN), and nothing is significant."""
    s = channel_scale(np.zeros(4), RECORD_FLOOR)
    assert np.all(s > 0) and np.all(np.zeros(4) / s == 0) and np.all(np.isfinite(1e-9 / s))
    assert not significant(np.zeros(4), RECORD_FLOOR).any()
    y = np.column_stack([np.full(100, 3.0), np.zeros(100), np.tile([1.0, -1.0], 50)])
    assert np.allclose(rms(y), [3.0, 0.0, 1.0])
