"""Issue 21 (session 30): one synthesis child for the design and the verification's aside
work (an early message on its pipe), the rotor-mode continuation apart from its end point,
the remembered frequency-response decompositions. Each must give the same numbers as the
work done in one process."""

from __future__ import annotations

import multiprocessing as mp
import os
import time

import numpy as np
import pytest


def _early_then_final(x, early=None):
    early(("design", x, os.getpid()))
    return ("entries", 2 * x, os.getpid())


def _early_then_raise(x, early=None):
    early(("design", x))
    raise ZeroDivisionError("after the design")


def _early_then_hang(x, early=None):
    early(("design", x))
    time.sleep(60)


def _early_raises_first(x, early=None):
    raise ValueError("before the design")


def test_limited_job_early_message_then_final():
    """The first wait gives the early message while the child runs on; the second its
    final result; a child that fails after the early message fails only the second wait;
    the time limit still stops a child that hangs after it; an error before it is
    re-raised by the first wait. No child is left running."""
    from rotorcli.control.hinf import LimitedJob
    from rotorcli.errors import CheckFailed

    job = LimitedJob(_early_then_final, (21,), 30.0, early=True)
    first = job.wait()
    assert first[:2] == ("design", 21) and first[2] != os.getpid()
    final = job.wait()
    assert final == ("entries", 42, first[2])
    job = LimitedJob(_early_then_raise, (1,), 30.0, early=True)
    assert job.wait() == ("design", 1)
    with pytest.raises(ZeroDivisionError, match="after the design"):
        job.wait()
    job = LimitedJob(_early_then_hang, (1,), 0.5, early=True)
    assert job.wait() == ("design", 1)
    t = time.monotonic()
    with pytest.raises(CheckFailed, match="did not finish within 0.5 s"):
        job.wait()
    assert time.monotonic() - t < 10
    job = LimitedJob(_early_raises_first, (1,), 30.0, early=True)
    with pytest.raises(ValueError, match="before the design"):
        job.wait()
    job = LimitedJob(_early_then_hang, (1,), 30.0, early=True)
    job.wait()
    job.cancel()  # stopped while it works on after its early message
    time.sleep(0.1)
    assert not mp.active_children()


def test_start_design_then_runs_in_the_child_after_sending_the_design(monkeypatch):
    """``then`` gets the design in the child after the design was sent: the first wait
    is the design (``then`` still sleeping), the second ``then``'s result (None if it
    raised); PlantData.adopt takes that job's entries as its aside child's."""
    from rotorcli.control import hinf as H
    from rotorcli.control.verify import PlantData

    monkeypatch.setattr(H, "bisect_and_back_off", lambda *a, **k: "design")

    def then(des):
        time.sleep(0.3)
        return {("digital", 1.0): (des, os.getpid())}

    t = time.monotonic()
    job = H.start_design(None, None, 0.1, timeout_s=30, then=then)
    assert job.wait() == "design" and time.monotonic() - t < 0.3 + 5
    data = PlantData(None)
    data.adopt(job, ("digital",))
    got = data.memo(("digital", 1.0), lambda: pytest.fail("computed here"))
    assert got[0] == "design" and got[1] != os.getpid()
    assert data._aside is None
    job = H.start_design(None, None, 0.1, timeout_s=30, then=lambda des: 1 / 0)
    assert job.wait() == "design"
    data.adopt(job, ("digital",))  # the child's work raised: computed here instead
    assert data.memo(("digital", 2.0), lambda: "here") == "here"
    time.sleep(0.1)
    assert not mp.active_children()


def test_frf_forms_are_remembered_without_changing_a_bit():
    """ss_frf on a system seen before (its decomposition remembered) gives the values of
    a fresh evaluation bit for bit, on both of its routes (well-conditioned eigenvectors,
    and the Schur route for a defective matrix); the memory stays bounded."""
    from rotorcli.control import verify as V

    rng = np.random.default_rng(3)
    n, m, p = 12, 3, 2
    A = rng.standard_normal((n, n)) - 4 * np.eye(n)
    B, C, D = rng.standard_normal((n, m)), rng.standard_normal((p, n)), np.zeros((p, m))
    J = -np.eye(n) + np.diag(np.ones(n - 1), 1)  # a Jordan block: cond(V) is huge
    s1, s2 = 1j * np.logspace(-1, 2, 37), 1j * np.logspace(0, 3, 11)
    for Am in (A, J):
        V._FRF_FORMS.clear()
        fresh = [V.ss_frf(Am, B, C, D, s) for s in (s1, s2)]
        V._FRF_FORMS.clear()
        V.ss_frf(Am, B, C, D, s1)  # remembered
        again = [V.ss_frf(Am, B, C, D, s) for s in (s1, s2)]
        for x, y in zip(fresh, again, strict=True):
            np.testing.assert_array_equal(x, y)
    assert V._frf_form(J, B, C)[0] == "schur" and V._frf_form(A, B, C)[0] == "eig"
    # the Schur route agrees with a solve per point
    want = np.stack([C @ np.linalg.solve(z * np.eye(n) - J, B) for z in s2])
    np.testing.assert_allclose(V.ss_frf(J, B, C, D, s2), want, rtol=1e-10, atol=1e-12)
    for k in range(2 * V._FRF_FORMS_MAX):
        V.ss_frf(A + k * np.eye(n) * 1e-3, B, C, D, s2)
    assert len(V._FRF_FORMS) <= V._FRF_FORMS_MAX


@pytest.fixture(scope="module")
def model(thesis_rig):
    """The thesis rig's model (conftest's session one)."""
    return thesis_rig[1]


def test_rotor_mode_path_aside_gives_the_same_shift(model):
    """The verification's aside work (sampled poles, rotor-mode continuation, loop curves)
    computed in a child, then the shift's end point taken from this process's closed-loop
    spectrum, gives the shift of one process bit for bit; the end point is the closed-loop
    eigenvalue nearest the continuation's last point (at gain 0.95), and the open-loop
    pole an eigenvalue of the plant."""
    from rotorcli import synth as S
    from rotorcli.control import hinf as H
    from rotorcli.control.pd import PDGains, pd_state_space
    from rotorcli.control.verify import PlantData

    Kc = H.SS(*pd_state_space(PDGains(1e5, 60.0, 3000.0), model.ki))
    Kd = H.discretise(Kc, 1e-4)
    sp = np.array([0.0, 150.0])
    ref = S.rotor_mode_shift(model, Kc, 0.0, PlantData(model))
    data = PlantData(model)
    data.aside(S._aside_calls(model, Kc, Kd, 1e-4, 0.0, sp), S.ASIDE_KINDS)
    data.closed_poles(0.0, (Kc.A, Kc.B, Kc.C, Kc.D))  # here, as the verification does
    got = S.rotor_mode_shift(model, Kc, 0.0, data)
    assert data._aside is None  # taken from the child
    assert got == ref
    open_pole, last = S.rotor_mode_path(model, Kc, 0.0, data)
    ev = data.closed_poles(0.0, (Kc.A, Kc.B, Kc.C, Kc.D))
    end = ev[np.argmin(np.abs(ev - last))]
    assert got["closed_pole_rad_s"] == [float(end.real), float(end.imag)]
    assert abs(end - last) < 0.02 * abs(end)  # the last step (gain 0.95 -> 1) is small
    lam = data.poles(0.0)  # eigvals, not eig's: equal to rounding relative to ||A||
    assert np.min(np.abs(lam - open_pole)) <= 1e-12 * np.abs(lam).max()
    assert not mp.active_children()


def test_nearest_of_two_separates_a_close_pair(monkeypatch, model):
    """Two eigenvalues nearly as near the shift (a ratio of distances 0.999: the single
    vector iteration cannot converge in 40 steps): the two-vector subspace iteration
    returns the nearer one, as the full spectrum does, with its eigenvector; a rotor-mode
    shift computed with it (on the thesis rig with its x1 bearing 0.1 % stiffer than the
    others, as an identified rig is: the nearly degenerate x/y pair of the rotor mode
    stalls the single vector) is the one computed without it (the full-spectrum fallback
    at those steps) bit for bit, since its end point comes from the full spectrum."""
    import scipy.linalg as sla

    import rotorcli.synth as S

    rng = np.random.default_rng(7)
    n = 30
    T = rng.standard_normal((n, n))
    lam = np.concatenate([[-0.1 + 5.0j, -0.1 + 5.005j], -0.2 - 1j * np.arange(1, n - 1)])
    A = T @ np.diag(lam) @ np.linalg.inv(T)
    sigma = -0.1 + 4.9j
    val, vec = S.nearest_eigenpair(A, sigma)
    assert vec is not None  # not the full-spectrum fallback
    assert abs(val - lam[0]) <= 1e-9 * abs(lam[0])
    assert np.linalg.norm(A @ vec - val * vec) <= 1e-8 * np.linalg.norm(A, 2)
    lu = sla.lu_factor(A - sigma * np.eye(n))
    x = rng.standard_normal(n) + 0j
    assert abs(S._nearest_of_two(lu, sigma, x / np.linalg.norm(x))[0] - lam[0]) <= 1e-9 * 5
    # on the rig: a PD controller's shift with and without the two-vector try
    import dataclasses

    from rotorcli.control import hinf as H
    from rotorcli.control.pd import pd_state_space, plant_pd_gains
    from rotorcli.control.verify import PlantData

    kn = model.kn.copy()
    kn[0] *= 1.001
    m = dataclasses.replace(model, kn=kn)
    Kc = H.SS(*pd_state_space(plant_pd_gains(m, 1e4), m.ki))
    data = PlantData(m)
    used = []
    real = S._nearest_of_two
    monkeypatch.setattr(S, "_nearest_of_two", lambda *a, **k: used.append(1) or real(*a, **k))
    with_two = S.rotor_mode_shift(m, Kc, 0.0, data)
    assert used  # the x/y pair of the nearly axisymmetric rotor: the single vector stalls
    monkeypatch.setattr(S, "_nearest_of_two", lambda *a, **k: None)
    data._cache = {k: v for k, v in data._cache.items()
                   if k[0] not in ("rotor_mode", "rotor_mode_path")}
    assert S.rotor_mode_shift(m, Kc, 0.0, data) == with_two


def test_kinds_by_speed_leave_the_other_speeds_here(monkeypatch):
    """A (kind, speed) pair names that kind's entries at that speed only: an entry of the
    kind at another speed is computed here at once, without waiting for the child, and
    the child's entry is taken when asked for (issue 21: the synthesis child computes the
    sampled loop's poles at every speed but the first)."""
    from rotorcli.control import hinf as H
    from rotorcli.control.verify import PlantData, aside_entries, of_kinds

    assert of_kinds(("digital", 25.0, 1e-4, b"K"), (("digital", 25.0),))
    assert not of_kinds(("digital", 0.0, 1e-4, b"K"), (("digital", 25.0),))
    assert of_kinds(("digital", 0.0, 1e-4), ("digital",))
    assert of_kinds(("gamma_post", b"P"), (("digital", 25.0), "gamma_post"))
    assert not of_kinds(("poles",), (("digital", 25.0), "gamma_post"))

    monkeypatch.setattr(H, "bisect_and_back_off", lambda *a, **k: "design")

    def then(des):
        time.sleep(0.6)
        data = PlantData(None)
        calls = [lambda d, s=s: d.memo(("digital", s, 1e-4), lambda: ("child", os.getpid()))
                 for s in (0.0, 25.0)]
        return aside_entries(data, calls, keep=(("digital", 25.0),))

    job = H.start_design(None, None, 0.1, timeout_s=30, then=then)
    assert job.wait() == "design"
    data = PlantData(None)
    data.adopt(job, (("digital", 25.0),))
    t = time.monotonic()
    assert data.memo(("digital", 0.0, 1e-4), lambda: "here") == "here"
    assert time.monotonic() - t < 0.3 and data._aside is not None  # not waited for
    got = data.memo(("digital", 25.0, 1e-4), lambda: pytest.fail("computed here"))
    assert got[0] == "child" and got[1] != os.getpid()
    assert data._aside is None and ("digital", 0.0, 1e-4) in data._cache
    assert data.memo(("digital", 0.0, 1e-4), lambda: "again") == "here"  # kept only 25 Hz
    time.sleep(0.1)
    assert not mp.active_children()


def test_the_forked_share_gives_the_one_process_controller(model, monkeypatch):
    """`synth hinf`'s design and verification with the work shared between this process
    and the synthesis child (the sampled loop's poles but at the first speed, the
    rotor-mode continuation and the norm there; the first speed's plant discretisation and
    the loop curves' poles here while the design runs) gives the controller, the
    verification, the loop curves, the singular values and the rotor-mode shift of the
    path that computes all of it here, bit for bit."""
    from pathlib import Path

    from rotorcli import synth as S
    from rotorcli.control.weights import load_weights

    w = load_weights(Path(__file__).resolve().parents[1] / "configs" /
                     "thesis_rig_weights.yaml")
    sp = np.array([0.0, 75.0, 150.0])
    shared = S._synth_hinf_once(model, "", w, sp)
    monkeypatch.setattr(mp, "get_all_start_methods", lambda: ["spawn"])
    here = S._synth_hinf_once(model, "", w, sp)
    assert shared.verified and here.verified
    for name in ("A", "B", "C", "D"):
        np.testing.assert_array_equal(getattr(shared.Kd, name), getattr(here.Kd, name))
    assert shared.gamma_post == here.gamma_post and shared.gamma == here.gamma
    for f in ("max_real_continuous", "spectral_radius_digital", "gm_db", "pm_deg",
              "sens_peak", "unb_closed", "closed_abs_d"):
        np.testing.assert_array_equal(getattr(shared.verification, f),
                                      getattr(here.verification, f), err_msg=f)
    assert shared.sigma.keys() == here.sigma.keys()
    for k, (sv, bound, label) in shared.sigma.items():
        np.testing.assert_array_equal(sv, here.sigma[k][0], err_msg=k)
        np.testing.assert_array_equal(bound, here.sigma[k][1], err_msg=k)
        assert label == here.sigma[k][2]
    assert shared.info["rotor_mode"] == here.info["rotor_mode"]
    for a, b in zip(vars(shared.loops).values(), vars(here.loops).values(), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert not mp.active_children()
