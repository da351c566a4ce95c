"""Stage `bias-study`: natural frequencies against bias current (Section 6.5.1, Table 6.3).

For each bias current the virtual rig is struck by a current impulse (`rotor measure --test
impulse --bias-current I`) and the rotor and secondary-shaft frequencies are picked from the
FFT of the response after the burst, with parabolic interpolation of the log magnitude (as
the thesis did); beside them, the model's eigenvalues at the same bias (Ky ~ ib^2, eq. 5.12).
The rotor mode is the lowest with most of its kinetic energy in the rotor, the shaft mode the
lowest with most of it in the secondary shafts; both are averaged over the axes/planes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import Rig
from .fe.assembly import Model
from .fe.modal import planar_damped_modes, system_matrices
from .measure import MeasureOptions, measure
from .sim.analysis import impulse_spectrum
from .sim.truth import Truth

THESIS_TABLE_6_3 = {0.0: (47.7, 114.8), 2.0: (47.0, 114.5), 3.0: (44.1, 111.9),
                    4.0: (41.0, 109.2), 5.0: (34.7, 108.5)}
#: default bias currents as fractions of the rig's nominal bias (a 3 A bias: 0, 2, 3, 4, 5 A
#: as Table 6.3), kept at or below the current limit
DEFAULT_FRACTIONS = (0.0, 2 / 3, 1.0, 4 / 3, 5 / 3)


def default_currents(model: Model) -> list[float]:
    """Bias currents A of a study of ``model``: :data:`DEFAULT_FRACTIONS` of its nominal
    bias, those above its smallest current limit left out."""
    ib = float(np.max(model.bias_current)) if len(model.bias_current) else 0.0
    lim = float(np.min(model.current_limit)) if len(model.current_limit) else 0.0
    return [round(f * ib, 6) for f in DEFAULT_FRACTIONS if f * ib <= lim + 1e-12]


@dataclass
class BiasRow:
    bias_current_a: float
    model_rotor_hz: float
    model_shaft_hz: float
    measured_rotor_hz: float
    measured_shaft_hz: float


def model_frequencies(model: Model, bias_a: float) -> tuple[float, float]:
    """(rotor, shaft) natural frequency (Hz) of the coupled model at bias ``bias_a`` A."""
    ib0 = float(np.max(model.bias_current)) if len(model.bias_current) else 0.0
    scale = bias_a / ib0 if ib0 > 0 else 0.0
    M, D, K = system_matrices(model, 0.0, bias_scale=scale)
    modes = planar_damped_modes(M, D, K, 24, rotor_rows=model.rotor.n_dof)
    ok = (modes.damping_ratio < 1.0) & (modes.frequency_hz > 1.0)
    rf = modes.rotor_fraction if modes.rotor_fraction is not None else np.ones(len(ok))
    f = modes.frequency_hz
    rotor = f[ok & (rf > 0.5)]
    shaft = f[ok & (rf <= 0.5)]
    return (float(np.mean(rotor[:2])) if len(rotor) else float("nan"),
            float(np.mean(np.sort(shaft)[:4])) if len(shaft) else float("nan"))


def bias_study(rig: Rig, truth: Truth, model: Model, currents: list[float], *,
               duration_s: float = 2.0, seed: int = 0) -> list[BiasRow]:
    """Table 6.3 from impulse records of the virtual rig and from ``model``'s eigenvalues."""
    rows = []
    for ib in currents:
        fr, fs = model_frequencies(model, ib)
        rec = measure(rig, truth, MeasureOptions(test="impulse", bias_current_a=ib,
                                                 duration_s=duration_s, seed=seed))
        ext = impulse_spectrum(rec, "external")
        inn = impulse_spectrum(rec, "internal")
        cols = range(len(rec.axes))
        mr = float(np.mean([ext.peak(0.7 * fr, 1.2 * fr, j)[0] for j in cols]))
        ms = float(np.mean([inn.peak(0.85 * fs, 1.15 * fs, j)[0] for j in cols]))
        rows.append(BiasRow(float(ib), fr, fs, mr, ms))
    return rows


def summary(rows: list[BiasRow], reference: str | None = None) -> dict:
    """The `--json` object; Table 6.3's values beside each row only for the thesis rig
    (``reference`` "thesis_ch6")."""
    table = []
    for r in rows:
        row = {"bias_current_a": r.bias_current_a,
               "rotor_hz": {"measured": r.measured_rotor_hz, "model": r.model_rotor_hz},
               "shaft_hz": {"measured": r.measured_shaft_hz, "model": r.model_shaft_hz}}
        if reference == "thesis_ch6":
            row["thesis_hz"] = THESIS_TABLE_6_3.get(r.bias_current_a)
        table.append(row)
    return {"table": table}
