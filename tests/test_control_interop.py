"""python-control interop (issue 18, item 2): controllers and plants as control.StateSpace
with named signals and dt; the sign convention u = +K y stated once
(rotorcli.control.interop.FEEDBACK_SIGN) and checked: the loop python-control closes from
the exported objects equals the one the verification uses, to 1e-9; margins on FRD data
against an analytic loop."""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np
import pytest

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def stiff_rig_text() -> str:
    """A rig that is not the thesis's: the thesis rig with a 50 mm (not 24.5 mm) solid
    centre, so its rotor mode is about three times higher, and no thesis reference."""
    text = (CONFIGS / "thesis_rig.yaml").read_text()
    assert "od: 0.0245, id: 0}" in text and "reference: thesis_ch6" in text
    return (text.replace("od: 0.0245, id: 0}", "od: 0.05, id: 0}")
            .replace("reference: thesis_ch6", "").replace("name: thesis_rig", "name: stiff"))


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    from rotorcli.config import load_rig
    from rotorcli.fe.assembly import assemble

    p = tmp_path_factory.mktemp("interop") / "stiff.yaml"
    p.write_text(stiff_rig_text())
    rig, _ = load_rig(p)
    return assemble(rig)


def _mimo_controller(a: int, n: int = 6, seed: int = 3):
    """A coupled (non-diagonal) stable continuous controller y (m) -> u (A), PD-like in
    scale, so that the interconnection is exercised off the diagonal too."""
    from rotorcli.control import hinf as H

    rng = np.random.default_rng(seed)
    A = -np.diag(rng.uniform(200, 3000, n)) + 50 * rng.standard_normal((n, n))
    B = 1e3 * rng.standard_normal((n, a))
    C = 1e2 * rng.standard_normal((a, n))
    D = -1e3 * (np.eye(a) + 0.2 * rng.standard_normal((a, a)))
    return H.SS(A, B, C, D)


class _Ctrl:
    def __init__(self, Kc, Kd, axes):
        self.Kc, self.Kd, self.axes, self.kind = Kc, Kd, axes, "test"


def test_adapter_is_python_control(model):
    """The package's SS (numpy only: python-control is not imported on the synthesis path,
    issue 21) converts to python-control, and its operations (c2d tustin/zoh, lft, the
    feedback state matrix, poles, the frequency response and DC gain) equal
    python-control's on the same data to rounding."""
    from rotorcli.control import hinf as H
    from rotorcli.control import ss as SSmod
    from rotorcli.control.interop import controller_ss, input_names, output_names

    Kc = _mimo_controller(len(model.axes))
    assert Kc.n == Kc.nstates == 6 and Kc.isctime() and not Kc.isdtime()
    ref = Kc.to_control()
    assert isinstance(ref, control.StateSpace)
    for x in "ABCD":
        np.testing.assert_array_equal(getattr(ref, x), getattr(Kc, x))
    Kd = H.discretise(Kc, 1e-4, "tustin")
    assert Kd.dt == 1e-4 and Kd.isdtime()
    # c2d equals the bilinear map written out, and python-control's c2d, both methods
    M = np.linalg.inv(np.eye(6) - 0.5e-4 * Kc.A)
    np.testing.assert_allclose(Kd.A, M @ (np.eye(6) + 0.5e-4 * Kc.A), rtol=1e-12, atol=1e-14)
    for method in ("tustin", "zoh"):
        ours, theirs = H.discretise(Kc, 1e-4, method), control.c2d(ref, 1e-4, method)
        for x in "ABCD":
            a, b = getattr(ours, x), getattr(theirs, x)
            assert np.abs(a - b).max() <= 1e-14 * np.abs(b).max(), (method, x)
    assert not np.allclose(H.discretise(Kc, 1e-4, "zoh").A, Kd.A, rtol=1e-9, atol=0)
    # poles, transfer matrix at a point, DC gain (continuous and discrete)
    np.testing.assert_allclose(np.sort_complex(Kc.poles()), np.sort_complex(ref.poles()),
                               rtol=1e-12)
    s0 = 2j * np.pi * 70.0
    np.testing.assert_allclose(Kc(s0), ref(s0), rtol=1e-11)
    np.testing.assert_allclose(Kc.dcgain(), ref.dcgain(), rtol=1e-11)
    np.testing.assert_allclose(Kd.dcgain(), control.c2d(ref, 1e-4, "tustin").dcgain(),
                               rtol=1e-9)
    # lft and the feedback state matrix: python-control's results on the same systems
    rng = np.random.default_rng(5)
    a = len(model.axes)
    P = H.SS(-np.diag(rng.uniform(1, 9, 5)) + rng.standard_normal((5, 5)),
             rng.standard_normal((5, 3 + a)), rng.standard_normal((2 + a, 5)),
             np.hstack([rng.standard_normal((2 + a, 3)),
                        np.vstack([rng.standard_normal((2, a)), np.zeros((a, a))])]))
    mine = SSmod.lft(P, Kc, nu=a, ny=a)
    theirs = P.to_control().lft(ref, nu=a, ny=a)
    for x in "ABCD":
        np.testing.assert_allclose(getattr(mine, x), getattr(theirs, x), rtol=1e-13,
                                   atol=1e-13 * np.abs(getattr(theirs, x)).max())
    G = H.SS(P.A, P.B[:, :a], P.C[:a], np.zeros((a, a)))
    Acl = SSmod.feedback_matrix(G.A, G.B, G.C, G.D, Kc.A, Kc.B, Kc.C, Kc.D, sign=+1)
    Aref = control.feedback(G.to_control(), ref, sign=+1).A
    np.testing.assert_allclose(Acl, Aref, rtol=1e-13, atol=1e-13 * np.abs(Aref).max())
    c = _Ctrl(Kc, Kd, list(model.axes))
    k = controller_ss(c)
    assert isinstance(k, control.StateSpace)
    assert k.dt == 1e-4 and k.input_labels == input_names(model.axes) == [
        "y_x1", "y_y1", "y_x2", "y_y2"]
    assert k.output_labels == output_names(model.axes)
    assert controller_ss(c, discrete=False).isctime()
    import pickle  # the synthesis runs in a child process

    back = pickle.loads(pickle.dumps(Kd))
    np.testing.assert_array_equal(back.A, Kd.A)
    assert back.dt == Kd.dt


def test_synthesis_path_does_not_import_python_control():
    """`import rotorcli.synth` and a design-plant closed loop leave python-control (and
    scipy.signal, which it imports) unloaded: its import cost a second per command
    (issue 21)."""
    from conftest import python_stdout

    out = python_stdout(
        "import sys, numpy as np; import rotorcli.synth; "
        "from rotorcli.control import hinf as H; "
        "K = H.SS(-np.eye(2), np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 1))); "
        "H.discretise(K, 1e-3, 'zoh'); H.discretise(K, 1e-3, 'tustin'); "
        "print(sorted(m for m in ('control', 'scipy.signal') if m in sys.modules))")
    assert out == "[]"


def test_sign_convention_closed_loop_equals_verification(model):
    """feedback(G, K, sign=FEEDBACK_SIGN) from the exported objects is the verification's
    closed loop (state matrix and sensitivity) to 1e-9; the other sign is not."""
    from rotorcli.control.interop import (
        FEEDBACK_SIGN,
        closed_loop,
        controller_ss,
        plant_ss,
    )
    from rotorcli.control.verify import (
        closed_loop_matrix,
        closed_loop_responses,
        full_frf,
        full_plant,
        ss_frf,
    )

    assert FEEDBACK_SIGN == +1
    Kc = _mimo_controller(len(model.axes))
    c = _Ctrl(Kc, Kc, list(model.axes))
    G = plant_ss(model, 40.0)
    K = controller_ss(c, discrete=False)
    pl = full_plant(model, 40.0)
    # the verification's loop, written out as a block matrix here (independent formula)
    Ahand = np.block([[pl.A + pl.Bu @ Kc.D @ pl.Crel, pl.Bu @ Kc.C], [Kc.B @ pl.Crel, Kc.A]])
    N = pl.n
    blocks = [(slice(0, N), slice(0, N)), (slice(0, N), slice(N, None)),
              (slice(N, None), slice(0, N)), (slice(N, None), slice(N, None))]

    def err(X):  # largest block-relative difference (the blocks differ by 1e10 in scale)
        return max(np.abs(X[r, c] - Ahand[r, c]).max() / np.abs(Ahand[r, c]).max()
                   for r, c in blocks)

    assert err(closed_loop(G, K).A) <= 1e-9
    assert err(closed_loop_matrix(pl, Kc.A, Kc.B, Kc.C, Kc.D)) <= 1e-9
    assert err(control.feedback(G, K).A) > 0.5  # python-control's default sign: another loop
    # frequency responses: the python-control loop (u added to the demand -> y, = S G),
    # evaluated with the package's ss_frf, against the FRF route the margins and |S| use.
    # Not 1e-9 here: two evaluations of a 200-state model near its 137 Hz mode agree to
    # ~3e-8 (python-control's own StateSpace.__call__ is off by 2e-3 there, so it is not
    # used on the full model)
    f = np.array([5.0, 60.0, 400.0])
    Sv = closed_loop_responses(full_frf(model, f, 40.0), np.stack([Kc(2j * np.pi * x)
                                                                   for x in f]))
    cl = closed_loop(G, K)
    Hc = ss_frf(cl.A, cl.B, cl.C, cl.D, 2j * np.pi * f)
    assert np.abs(Hc - Sv["rel_u"]).max() <= 1e-6 * np.abs(Sv["rel_u"]).max()
    # the named plant with disturbance channels holds the same G
    Gd = plant_ss(model, 40.0, disturbance=True)
    assert Gd.input_labels[:4] == G.input_labels and Gd.output_labels[:4] == G.output_labels
    np.testing.assert_array_equal(Gd.B[:, :4], G.B)


def test_sampled_loop_matches_digital_loop_matrix(model):
    from rotorcli.control import hinf as H
    from rotorcli.control.interop import controller_ss, plant_ss, sampled_loop
    from rotorcli.control.verify import digital_loop_matrix, full_plant

    Kc = _mimo_controller(len(model.axes))
    Kd = H.discretise(Kc, 1e-4)
    c = _Ctrl(Kc, Kd, list(model.axes))
    lam_c = np.linalg.eigvals(sampled_loop(plant_ss(model, 0.0), controller_ss(c)).A)
    lam_v = np.linalg.eigvals(digital_loop_matrix(full_plant(model, 0.0), 1e-4, Kd.A, Kd.B,
                                                  Kd.C, Kd.D))
    d = max(np.min(np.abs(lam_v - x)) for x in lam_c)
    d2 = max(np.min(np.abs(lam_c - x)) for x in lam_v)
    assert max(d, d2) < 1e-9


def test_loop_margins_on_frd_analytic():
    """L(s) = k / (s (s + 1) (s + 2)): phase -180 deg at w = sqrt(2), |L| = k / 6 there, so
    GM = 6 / k (eq. of any control text); the phase margin from |L(j wc)| = 1 solved here."""
    from rotorcli.control.verify import loop_margins

    k = 1.5
    w = np.logspace(-2, 2, 3000)
    s = 1j * w
    L = k / (s * (s + 1) * (s + 2))
    m = loop_margins(L, w / (2 * np.pi))
    assert m["gm_db"] == pytest.approx(20 * np.log10(6 / k), abs=1e-3)
    assert m["gm_freq_hz"] == pytest.approx(np.sqrt(2) / (2 * np.pi), rel=1e-4)
    wc = np.roots([1, 0, 5, 0, 4, 0, -k**2])  # |j w (j w + 1)(j w + 2)|^2 = k^2
    wc = float(np.max(wc[np.isreal(wc)].real))
    pm = 180 + np.degrees(-np.pi / 2 - np.arctan(wc) - np.arctan(wc / 2))
    assert m["pm_deg"] == pytest.approx(pm, abs=1e-2)
    assert m["gm_lower_db"] == -np.inf


# ------------------------------------------------------------------------------------------
# issue 21: the fast evaluations against the ones they replace


def test_frd_margins_is_python_controls_algorithm():
    """frd_margins (the spline evaluated per grid) returns exactly what python-control's
    stability_margins on the same FRD returns, for a loop with several gain and phase
    crossings, a sharp resonance and a delay; stab=False changes none of GM, PM and their
    frequencies."""
    import warnings

    from rotorcli.control.verify import frd_margins

    w = np.logspace(0, 4, 900)
    s = 1j * w
    res = 2e5 / (s**2 + 2 * 0.01 * 300 * s + 300.0**2)  # lightly damped mode at 300 rad/s
    L = 40 * (s + 20) / (s * (s + 4) * (s / 2000 + 1)) * (1 + res) * np.exp(-s * 2e-4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = control.stability_margins(control.frd(L, w), returnall=True)
        ours = frd_margins(L, w)
        fast = frd_margins(L, w, stab=False)
    assert len(np.atleast_1d(ref[3])) >= 2 and len(np.atleast_1d(ref[4])) >= 2
    for a, b in zip(ref, ours, strict=True):
        np.testing.assert_array_equal(np.atleast_1d(a), np.atleast_1d(b))
    for k in (0, 1, 3, 4):
        np.testing.assert_array_equal(np.atleast_1d(ref[k]), np.atleast_1d(fast[k]))


def test_modal_and_synchronous_frf_against_direct_solves(model):
    """The modal full-model responses (one eigendecomposition per speed) equal direct
    solves of the dynamic stiffness to 1e-7 of the largest response; the batched
    synchronous sweep equals one direct solve per speed; the Schur-based state-space
    response equals a solve per point on a badly scaled 200-state loop."""
    from rotorcli.control.verify import (
        _ss_frf_schur,
        full_frf,
        full_modal,
        full_plant,
        synchronous_frf,
    )

    f = np.unique(np.concatenate([np.logspace(0, 3.5, 200), [137.0, 137.5]]))
    for sp in (0.0, 120.0):
        d = full_frf(model, f, sp, method="direct")
        m = full_frf(model, f, sp, method="modal")
        for k in ("rel_u", "abs_u", "rel_d", "abs_d"):
            x, y = getattr(d, k), getattr(m, k)
            assert np.abs(x - y).max() <= 1e-7 * np.abs(x).max(), (sp, k)
        mod = full_modal(model, sp)
        lam = np.linalg.eigvals(full_plant(model, sp).A)  # the same open-loop poles
        assert max(np.min(np.abs(mod.lam - z)) / abs(z) for z in lam) < 1e-7
    Fu = np.zeros((model.n_dof, 1), complex)
    Fu[3, 0], Fu[4, 0] = 1.0, -1j
    speeds = np.array([5.0, 60.0, 140.0])
    sy = synchronous_frf(model, speeds, Fu)
    for i, sp in enumerate(speeds):
        one = full_frf(model, np.array([sp]), sp, extra_forces=Fu, method="direct")
        np.testing.assert_allclose(sy.abs_w[i], one.abs_w[0], rtol=1e-12, atol=0)
        np.testing.assert_allclose(sy.rel_u[i], one.rel_u[0], rtol=1e-12, atol=0)
    pl = full_plant(model, 40.0)
    A, B, C = pl.A, pl.Bu, pl.Crel
    sv = 2j * np.pi * np.array([3.0, 50.0, 137.0, 900.0])
    H = _ss_frf_schur(A, B, C, np.zeros((C.shape[0], B.shape[1])), sv)
    eye = np.eye(A.shape[0])
    Hd = np.stack([C @ np.linalg.solve(x * eye - A, B) for x in sv])
    # two evaluations of this 200-state model near its 137 Hz mode agree to ~3e-8 (see
    # test_sign_convention_closed_loop_equals_verification); unbalanced, the Schur route
    # was 4e-5 off
    assert np.abs(H - Hd).max() <= 1e-7 * np.abs(Hd).max()
