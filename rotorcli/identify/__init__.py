"""Stage `identify`: fit physical parameters of the model to PRBS test records (Section 6.3).

The test system of eq. 6.18-6.19 is linear in the factors theta (see
:mod:`rotorcli.identify.params`, docs/params.md)::

    K(theta) = K0 + sum_i (theta_i - 1) dK_i,  C(theta) = C0 + sum_i (theta_i - 1) dC_i,
    kn(theta), ki(theta) per bearing axis,
    M q'' + C q' + (K - Bf diag(kn) Bf^T) q = Bf diag(ki) i                     (eq. 3.18)

It is simulated on a fixed modal basis (undamped modes of the stage's starting model up to
``basis_max_hz`` plus the static deflections under the bearing forces, Rayleigh-Ritz; the
deltas are projected once per stage) and fitted by bounded nonlinear least squares
(``scipy.optimize.least_squares``) to the internal and external sensors together:

- frequency stages: H1 FRFs (Welch, Hann, 50 % overlap) of the measured and the simulated
  outputs to the recorded currents, log-magnitude error with the bin's noise floor added
  to both, log((|H_sim| + sigma_H) / (|H| + sigma_H)), plus (weighted) phase error,
  weighted by each bin's signal-to-noise ratio |H| / sigma_H (the floor keeps a bin of an
  entry the model has as exactly zero, e.g. x to y at rest, from dominating the cost with
  log(1e-12): it pulled a nominal fit 10-20 % off). The simulated FRF goes through the same
  estimator so that leakage biases both alike; the window's smoothing widens the basin of
  convergence that the time-domain output error of lightly damped modes lacks;
- time stages: output error (ZOH discretisation at the record's rate, exact convolution
  with the discrete impulse response from rest), each channel normalised by its RMS.

Each stage bounds every free factor to +-``stage_width`` about its previous value (inside
the factor's absolute bounds); a factor that ends on a stage bound and may ``widen`` gets
``widen_factor`` x the width in the next stage, and time stages are repeated (up to
``max_extra_stages``) while that happens.

With ``freeze_unidentifiable``, after the first time stage (at a fitted point, so that
s^2 is close to the noise level) the factors these records cannot determine are fixed at
their current values for the remaining stages and reported as not identifiable
(:func:`unidentifiable`: a pair with |r| > ``unidentifiable_correlation`` keeps its better
determined member; then relative standard errors above ``unidentifiable_stderr`` go).

Small-signal factors: the linear test system fitted to records of a nonlinear bearing
(eq. 5.9) finds the describing-function kn, ki at the test amplitude, not the tangent values
of eq. 5.12 that control design needs. With ``small_signal`` (default) the reported factors
are the fitted ones less their first-order nonlinearity shift (:func:`nonlinearity_shift`,
from the fitted model's own gap displacements; on the thesis rig at 0.02 A it reproduces the
noise-free fit's kn bias within 10 %, +2.0 to +3.3e-4), and ``NONLINEARITY_SHIFT_UNCERTAINTY``
x the shift enters the standard error in quadrature; without it the fitted factors are
reported and the whole shift enters the standard error.

Standard errors (issue 16): from the final time-domain Jacobian J and residual r, the
sandwich (HAC, Newey-West) estimate A^-1 B A^-1 m / (m - p), A = J^T J, B the Bartlett-
windowed long-run covariance of the per-sample scores g_t = sum_c J_tc r_tc with a lag window
of max(4 (N/100)^(2/9), 5 tau) samples, tau the scores' integrated autocorrelation time
(:func:`.stats.score_covariance`); never below the textbook s^2 (J^T J)^-1. A white residual
gives both alike; a coloured one (model error, filtering) widens the intervals. Factors held
fixed (frozen, or on a stage bound: :func:`.stats.final_at_bound`) are conditioned on and
reported without a standard error; a fitted factor whose 2-sigma interval is wider than its
range, or whose pair correlation leaves the cost flat (profiled at +-2 sigma), is reported
"not identifiable from these records" with the record that would determine it
(:func:`.fit.undetermined_factors`). Coverage over 20 random truths of a one-bearing rig:
tests/test_identify_honest.py; over two geometries: benchmarks/bench_identify.py. The
earlier measurement on the thesis rig (residual autocorrelation time 0.7-1.2 samples) still
holds there: HAC and textbook agree on its white-residual records.

Records at several bias currents: each record is simulated with kn x (ib / ib_model)^2 and
ki x (ib / ib_model) (eq. 5.12 with k0 and g0 fixed), one set of factors for all; with
``bearings_per_bias`` the bearing factors are fitted per bias instead
(:func:`.model.per_bias_system`). Either way the k0 and g0 that kn and ki imply together are
reported per axis (:func:`.artifact.bearing_constants`). A ``sensor_scale`` factor scales a
sensor's output row (a calibration error, which would otherwise end up in ki).

PRBS records at a rate that the PRBS clock does not divide (5 kHz, 400 Hz clock): the
current switches between samples (:func:`prbs_edges`) and :func:`simulate` integrates the
step at its true time instead of the next sample's.

Package layout: :mod:`.params` (the parameters file), :mod:`.model` (the parametrised and
the reduced test system, the identified model), :mod:`.data` (records prepared for fitting,
their simulation, the FRF estimate), :mod:`.error` (the one record-error definition, also
used by `rotor diagnose`), :mod:`.stats` (Jacobian, covariance, identifiability),
:mod:`.fit` (the staged driver), :mod:`.artifact` (summary and artifact), :mod:`.figures`.
"""

from __future__ import annotations

from .artifact import (
    _nominal,
    bearing_constants,
    build_identified,
    explain_correlations,
    summary,
    write_identified,
)
from .data import (
    FRF,
    RecordData,
    check_frf_records,
    check_sample_rates,
    delayed_input,
    prbs_edges,
    prepare,
    simulate,
    welch_frf,
)
from .error import RecordError, fit_table, nrmse, offset_free, record_error
from .fit import (
    CORRELATED,
    NONLINEARITY_SHIFT_UNCERTAINTY,
    Identification,
    StageResult,
    _residual_freq,
    _residual_time,
    identify,
)
from .model import (
    TWO_PI,
    ParamSystem,
    ReducedSystem,
    basis_error,
    identified_model,
    natural_frequencies,
    param_system,
    per_bias_system,
    reduced_system,
)
from .params import KINDS, ParamsFile, check_against, load_params, parse_params
from .stats import _jacobian, covariance, nonlinearity_shift, unidentifiable

__all__ = [
    "CORRELATED", "FRF", "KINDS", "NONLINEARITY_SHIFT_UNCERTAINTY", "TWO_PI", "Identification",
    "ParamSystem", "ParamsFile", "RecordData", "RecordError", "record_error", "ReducedSystem",
    "StageResult", "_jacobian", "bearing_constants", "per_bias_system",
    "_nominal", "_residual_freq", "_residual_time", "basis_error", "build_identified",
    "check_against", "check_frf_records", "check_sample_rates", "covariance",
    "delayed_input", "explain_correlations", "fit_table", "identified_model", "identify",
    "load_params", "natural_frequencies", "nonlinearity_shift", "nrmse", "offset_free",
    "param_system", "parse_params", "prbs_edges", "prepare", "reduced_system", "simulate",
    "summary", "unidentifiable", "welch_frf", "write_identified",
]
