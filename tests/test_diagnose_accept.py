"""Issue 15: an effect is accepted only if the held-out data bear it out in every band.

The held-out check (:func:`rotorcli.diagnose.rank.held_out`) compares, per octave band of
128-sample blocks, the change an effect makes to the residual with what the unseen
residual holds along it (:func:`~rotorcli.diagnose.rank.band_support`). A real effect's
change is borne out everywhere it acts (a ~ 1); an effect that only lowers a residual it
does not describe is borne out in one band and contradicted in another.

Reproduced failures: benchmark seeds 63 and 78 (a support dead band, outside the library)
had an amplifier lag (error 1.21 -> 0.98) and an internal sensor scale (1.06 -> 1.00)
accepted beside ~55 "unexplained" peaks; with the band test nothing is accepted.
"""

from __future__ import annotations

import numpy as np
import pytest

from rotorcli.diagnose import rank

FS = 2000.0


def _tone(f_hz: float, n: int, phase: float = 0.0) -> np.ndarray:
    t = np.arange(n) / FS
    return np.sin(2 * np.pi * f_hz * t + phase)


def test_octave_bands_cover_every_bin_once():
    bands = rank.octave_bands(128)
    allbins = np.concatenate(bands)
    assert np.array_equal(allbins, np.arange(65))
    assert [len(b) for b in bands] == [1, 1, 2, 4, 8, 16, 33]  # Nyquist in the top octave


def test_band_products_add_up_to_the_time_domain_product():
    """Parseval: the bands of a block sum to the block's weighted inner product."""
    rng = np.random.default_rng(0)
    n = 128 * 6
    a, b = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    w = np.array([1.0, 2.0, 0.5])
    m = np.ones(n, bool)
    m[128:256] = False  # one block held out of the test
    P = rank.band_products(a, b, w, m)
    assert P.shape == (5, 7)
    blocks = [k for k in range(6) if k != 1]
    direct = [np.sum((a[k * 128:(k + 1) * 128] * w) * (b[k * 128:(k + 1) * 128] * w))
              for k in blocks]
    assert np.allclose(P.sum(axis=1), direct, rtol=1e-10)


def test_band_support_recovers_the_share_borne_out_per_band():
    """The residual holds all of the effect's change at 312.5 Hz and a fifth of it at
    46.9 Hz (both on a bin of the 128-sample blocks, so neither leaks into another band):
    a ~ 1 and ~ 0.2 there, and only the 46.9 Hz band is refused."""
    rng = np.random.default_rng(1)
    n = 128 * 40
    low, high = _tone(3 * FS / 128, n)[:, None], _tone(20 * FS / 128, n, 0.3)[:, None]
    change = np.hstack([low + high, 2 * (low + high)])       # what the effect changes
    r0 = np.hstack([0.2 * low + high, 2 * (0.2 * low + high)]) + 0.05 * rng.normal(
        size=(n, 2))                                         # what the data hold
    w, m = np.ones(2), np.ones(n, bool)
    a, sd = rank.band_support(rank.band_products(r0, change, w, m),
                              rank.band_products(change, change, w, m))
    lo_band, hi_band = 2, 5  # 31-47 Hz and 250-484 Hz
    assert a[lo_band] == pytest.approx(0.2, abs=0.05)
    assert a[hi_band] == pytest.approx(1.0, abs=0.05)
    bad = rank.inconsistent_bands(a, sd)
    assert bad[lo_band] and not bad[hi_band]
    assert np.flatnonzero(bad).tolist() == [lo_band]


def test_a_real_change_in_noise_is_borne_out_everywhere():
    """The residual is the effect's own broadband change plus white noise: no band refused
    (the test can pass), and a change twice what the data need (a = 2) is not refused either
    (one-sided: data asking for more of the effect confirm it)."""
    rng = np.random.default_rng(2)
    n = 128 * 30
    change = rng.normal(size=(n, 4))
    w, m = np.ones(4), np.ones(n, bool)
    for share in (1.0, 2.0):
        r0 = share * change + 0.5 * rng.normal(size=(n, 4))
        a, sd = rank.band_support(rank.band_products(r0, change, w, m),
                                  rank.band_products(change, change, w, m))
        assert np.allclose(a, share, atol=0.15)
        assert not rank.inconsistent_bands(a, sd).any()


@pytest.mark.slow
@pytest.mark.parametrize("seed", [63, 78])
def test_support_dead_band_gets_no_library_effect(monkeypatch, seed):
    """Benchmark seeds 63 and 78 (a support dead band): nothing accepted, the residual
    reported unexplained; before the band test an amplifier lag (63) and an internal
    sensor scale (78) were accepted with the error barely lowered."""
    from rotorcli.diagnose.cases import case_records, identified, make_case
    from rotorcli.diagnose.stage import run, summary

    case = make_case(seed)
    assert case.kind == "outside" and case.effects == ["dead_band"]
    model, _, text = identified(case, 1.0)
    d = run(model, case_records(case, 1.0), rig_text=text)
    s = summary(d)
    assert s["chosen"] == []
    assert len(s["unexplained"]) >= 10
    refused = [c for c in s["candidates"] if c.get("held_out")
               and c["held_out"].get("inconsistent_hz")]
    assert refused, "the candidate that used to pass must be refused by the band test"
    assert any("does not hold in every band" in r for c in refused
               for r in c["rejected_because"])
