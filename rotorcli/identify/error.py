"""The error of a simulated record against a measured one (one definition, shared by
`rotor identify` and `rotor diagnose`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..normalise import RECORD_FLOOR, channel_scale
from .data import RecordData, simulate
from .model import ReducedSystem


def offset_free(e: np.ndarray) -> np.ndarray:
    """The output error (N, ny) with its per-channel mean removed.

    The rig's sensors read relative to their initial readings (Section 7.1), and a static
    offset (bearing eccentricity, sensor zero) is no dynamics to identify: one constant per
    channel is eliminated from the fit; `rotor diagnose` looks at the offsets themselves.
    """
    return e - e.mean(axis=0)


@dataclass(frozen=True)
class RecordError:
    """The error of simulated against measured records: ``channels`` (ny,) per-channel NRMSE,
    ``total`` the RMS over channels (both dimensionless)."""

    channels: np.ndarray
    total: float

    def as_dict(self, labels: list[str]) -> dict[str, float]:
        """{label: NRMSE, ..., 'overall': total}, as `rotor identify` reports it."""
        out = {lab: float(v) for lab, v in zip(labels, self.channels, strict=True)}
        out["overall"] = float(self.total)
        return out


def record_error(y_sim: np.ndarray | Sequence[np.ndarray],
                 y_meas: np.ndarray | Sequence[np.ndarray],
                 remove_offset: bool = True) -> RecordError:
    """THE error of a model against records (docs/params.md, "the error"), used by
    `rotor identify` (fit_before / fit_after) and `rotor diagnose`.

    ``y_sim``, ``y_meas``: one record (N, ny) m or a list of records (N_k, ny) of the same
    channels (pooled). Per record the residual's per-channel mean is removed
    (:func:`offset_free`: sensors read relative to their initial value, a static offset is
    not dynamics; ``remove_offset`` False keeps it) and the measurement's mean is removed.
    Per channel c::

        e_c = sqrt(sum_k sum_t r_kc(t)^2) / scale_c,
        scale_c = max(S_c, RECORD_FLOOR x max_j S_j),  S_c = sqrt(sum_k sum_t (y_kc - mean)^2)

    (:func:`rotorcli.normalise.channel_scale`: a dead channel is measured against 1e-3 of the
    largest channel, not its own round-off); ``total`` = sqrt(mean_c e_c^2), the RMS over
    channels, which is the fit's cost (each channel weighted by 1 / scale_c) in NRMSE form.
    """
    sims = [y_sim] if isinstance(y_sim, np.ndarray) else list(y_sim)
    meas = [y_meas] if isinstance(y_meas, np.ndarray) else list(y_meas)
    if len(sims) != len(meas) or not sims:
        raise ValueError("record_error needs as many simulated as measured records (>= 1)")
    num = 0.0
    den = 0.0
    for s, y in zip(sims, meas, strict=True):
        s = np.asarray(s, float)
        y = np.asarray(y, float)
        if s.shape != y.shape or s.ndim != 2:
            raise ValueError(f"record shapes differ or are not (N, ny): {s.shape}, {y.shape}")
        r = s - y
        if remove_offset:
            r = offset_free(r)
        num = num + np.sum(r**2, axis=0)
        den = den + np.sum((y - y.mean(axis=0)) ** 2, axis=0)
    e = np.sqrt(num) / channel_scale(np.sqrt(den), RECORD_FLOOR)
    return RecordError(e, float(np.sqrt(np.mean(e**2))))


def nrmse(y_sim: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Per channel NRMSE (ny,) of one record y_sim, y (N, ny) m: ``record_error(...).channels``
    (offset-free residual, scale floored at RECORD_FLOOR x the largest channel's)."""
    return record_error(y_sim, y).channels


def fit_table(rs: ReducedSystem, theta: np.ndarray, data: list[RecordData]
              ) -> tuple[dict[str, float], list[np.ndarray]]:
    """:func:`record_error` of the reduced test system at ``theta`` over all records, as
    {channel: NRMSE, 'overall': total}, with the simulated outputs."""
    sims = [simulate(rs, theta, d) for d in data]
    err = record_error(sims, [d.y for d in data])
    return err.as_dict(rs.ps.output_labels), sims
