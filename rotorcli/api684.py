"""API 684 (and API 617) amplification factor and separation margin of critical speeds.

Small pure functions. Speeds in Hz (any consistent unit works), margins as fractions
(0.16 = 16 %).

- Amplification factor from the 1x response (API 684 half-power method): the peak speed
  divided by the width between the two speeds where the amplitude is the peak / sqrt(2),
  ``AF = N_c / (N_2 - N_1)``.
- Amplification factor from the modal damping ratio: ``AF = 1 / (2 zeta)`` (the half-power
  bandwidth of a single mode is 2 zeta N_c).
- Required separation margin (API 617 / API 684): none for AF < 2.5; for a critical below
  the operating range ``min(16, 17 (1 - 1/(AF - 1.5)))`` %, above it
  ``min(26, 10 + 17 (1 - 1/(AF - 1.5)))`` %.
- Actual separation margin: below the range ``(N_min - N_c) / N_c``, above it
  ``(N_c - N_max) / N_max``; a critical inside the operating range has a negative margin (its
  distance to the nearer end, as a fraction of that end, with a minus sign).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

HALF_POWER = 1 / math.sqrt(2)
AF_NO_MARGIN = 2.5  # below this amplification factor no separation margin is required
ZETA_ZERO = 1e-9  # a damping ratio below this is round-off of an undamped mode: AF inf


@dataclass(frozen=True)
class HalfPower:
    """The half-power points of one resonance peak: peak speed and amplitude, the speeds
    N1 < N_c < N2 where the amplitude is peak / sqrt(2) (NaN where the curve does not fall
    that far on that side), and AF = N_c / (N2 - N1) (NaN where unresolved)."""

    peak_speed: float
    peak_amplitude: float
    n1: float
    n2: float
    af: float


def modal_af(zeta: float) -> float:
    """Amplification factor 1 / (2 zeta) of a mode of damping ratio ``zeta``; inf for zeta <= 0."""
    return math.inf if zeta <= ZETA_ZERO else 1.0 / (2.0 * zeta)


def _crossing(x0: float, x1: float, y0: float, y1: float, level: float) -> float:
    """Linear interpolation of the x where y crosses ``level`` between (x0, y0) and (x1, y1)."""
    return x0 + (level - y0) * (x1 - x0) / (y1 - y0) if y1 != y0 else x0


def half_power(speeds: np.ndarray, amplitude: np.ndarray, i_peak: int) -> HalfPower:
    """Half-power points around the peak at index ``i_peak`` of ``amplitude`` (s,) against
    ``speeds`` (s,), increasing. Each side is searched until the curve falls below
    peak / sqrt(2) or rises again above the peak (a neighbouring, larger resonance). A
    bandwidth narrower than two speed steps is not resolved by the curve (an undamped or
    nearly undamped mode): AF is then NaN."""
    s = np.asarray(speeds, dtype=float)
    a = np.abs(np.asarray(amplitude, dtype=float))
    pk = float(a[i_peak])
    level = HALF_POWER * pk
    n1 = n2 = math.nan
    for j in range(i_peak, 0, -1):
        if a[j - 1] > pk:
            break
        if a[j - 1] < level:
            n1 = _crossing(s[j - 1], s[j], a[j - 1], a[j], level)
            break
    for j in range(i_peak, len(a) - 1):
        if a[j + 1] > pk:
            break
        if a[j + 1] < level:
            n2 = _crossing(s[j], s[j + 1], a[j], a[j + 1], level)
            break
    step = float(np.max(np.diff(s[max(i_peak - 2, 0):i_peak + 3]), initial=0.0))
    ok = math.isfinite(n1) and math.isfinite(n2) and n2 - n1 > 2 * step
    af = float(s[i_peak]) / (n2 - n1) if ok else math.nan
    return HalfPower(float(s[i_peak]), pk, n1, n2, af)


def peak_near(speeds: np.ndarray, amplitude: np.ndarray, speed: float, rel: float = 0.15
              ) -> int | None:
    """Index of the largest local maximum of ``amplitude`` within ``speed`` (1 +- rel), or
    None when there is none (the critical speed is outside the response's range, or the
    curve is monotonic there)."""
    s = np.asarray(speeds, dtype=float)
    a = np.abs(np.asarray(amplitude, dtype=float))
    idx = np.flatnonzero((s >= speed * (1 - rel)) & (s <= speed * (1 + rel)))
    best = None
    for i in idx:
        if 0 < i < len(a) - 1 and a[i] >= a[i - 1] and a[i] >= a[i + 1] and a[i] > 0:
            if best is None or a[i] > a[best]:
                best = int(i)
    return best


def required_margin(af: float, above: bool) -> float:
    """API 617 / 684 required separation margin (fraction) of a critical of amplification
    factor ``af``: 0 for AF < 2.5; below the operating range min(16, 17 (1 - 1/(AF-1.5))) %,
    ``above`` it min(26, 10 + 17 (1 - 1/(AF-1.5))) %. An unknown (NaN) AF is taken as
    infinite (the largest requirement)."""
    if math.isfinite(af) and af < AF_NO_MARGIN:
        return 0.0
    base = 17.0 * (1 - 1 / (af - 1.5)) if math.isfinite(af) else 17.0
    return (min(26.0, 10.0 + base) if above else min(16.0, base)) / 100.0


def separation_margin(critical: float, op_min: float, op_max: float) -> tuple[float, str]:
    """(actual separation margin as a fraction, position 'below' | 'above' | 'inside') of a
    critical speed against the operating range [op_min, op_max]. Inside the range the
    margin is negative: minus the distance to the nearer end, relative as for that side."""
    if critical < op_min:
        return (op_min - critical) / critical, "below"
    if critical > op_max:
        return (critical - op_max) / op_max, "above"
    lo = (critical - op_min) / critical if critical > 0 else 0.0
    hi = (op_max - critical) / op_max if op_max > 0 else 0.0
    return -min(lo, hi), "inside"


@dataclass(frozen=True)
class Critical:
    """One critical speed assessed against API 684: speed, whirl, modal damping ratio, AF
    from the modal damping and from the half-power bandwidth of the 1x response (NaN where
    that is unresolved), the actual and required separation margin (fractions), and
    whether the requirement is met."""

    speed_hz: float
    whirl: str
    damping_ratio: float
    af_modal: float
    af_half_power: float
    n1_hz: float
    n2_hz: float
    position: str
    margin: float
    required: float
    ok: bool

    def as_json(self) -> dict:
        """JSON-safe dict: NaN and inf become None."""
        out = asdict(self)
        for k, v in out.items():
            if isinstance(v, float) and not math.isfinite(v):
                out[k] = None
            elif isinstance(v, float):
                out[k] = round(v, 6)
        return out


def campbell_damping(campbell, speed_hz: float) -> float:
    """Damping ratio of the mode that meets the 1x line at ``speed_hz`` in a
    :class:`rotorcli.fe.modal.Campbell`: the mode whose frequency (interpolated at that
    speed) is nearest to it."""
    sp = campbell.speeds_hz
    f = np.array([np.interp(speed_hz, sp, campbell.frequency_hz[:, k])
                  for k in range(campbell.frequency_hz.shape[1])])
    k = int(np.argmin(np.abs(f - speed_hz)))
    return float(np.interp(speed_hz, sp, campbell.damping_ratio[:, k]))


def assess(criticals: list[tuple[float, str]], damping: list[float], op_min: float,
           op_max: float, speeds: np.ndarray | None = None,
           amplitude: np.ndarray | None = None) -> list[Critical]:
    """Assess every critical speed (speed Hz, whirl) with its modal damping ratio against
    the operating range [op_min, op_max] Hz. With a 1x response ``amplitude`` (s,) over
    ``speeds`` (s,) Hz the half-power AF is taken from its peak near each critical (a peak
    goes to the critical nearest to it only: a backward critical that unbalance does not
    excite gets none); the required margin uses the half-power AF where it is resolved,
    else the modal one."""
    out = []
    at = np.array([c[0] for c in criticals])
    for (sc, whirl), z in zip(criticals, damping, strict=True):
        afm = modal_af(z)
        hp = HalfPower(math.nan, math.nan, math.nan, math.nan, math.nan)
        if speeds is not None and amplitude is not None:
            i = peak_near(speeds, amplitude, sc)
            if i is not None and np.argmin(np.abs(at - speeds[i])) == list(at).index(sc):
                hp = half_power(speeds, amplitude, i)
        af = hp.af if math.isfinite(hp.af) else afm
        sm, pos = separation_margin(sc, op_min, op_max)
        req = required_margin(af, above=pos == "above")
        out.append(Critical(sc, whirl, z, afm, hp.af, hp.n1, hp.n2, pos, sm, req,
                            bool(req == 0 or sm >= req)))
    return out
