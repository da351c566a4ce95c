"""Truth effect `base_plate` (issue 4): a flexible base plate under the supports (Section
7.3.2: 20 mm aluminium, 1.5 x 0.75 m, about 61 kg) adds a lightly damped mode."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rotorcli.config import parse_rig
from rotorcli.errors import InputError
from rotorcli.fe.modal import coupled_modes, member_modes
from rotorcli.measure import MeasureOptions, measure
from rotorcli.sim.analysis import impulse_spectrum
from rotorcli.sim.truth import parse_truth, virtual_rig

RIG = (Path(__file__).resolve().parents[1] / "configs" / "thesis_rig.yaml").read_text()


def truth(section: str):
    rig = parse_rig(RIG + "\ntruth:\n" + section)
    return rig, parse_truth(rig)


def test_plate_alone_has_its_frequency_and_leaves_the_rig_unchanged():
    rig, tr = truth("  base_plate: {mass: 60.75, frequency_hz: 70, supports: []}\n")
    vr = virtual_rig(rig, tr)
    f = member_modes(vr.model, "base_plate", 2).frequency_hz
    np.testing.assert_allclose(f, [70.0, 70.0], rtol=1e-3)  # x and y, rigid plate on springs
    nominal = virtual_rig(*truth("  {}\n"))
    a = coupled_modes(vr.model, 0, 4).frequency_hz
    b = coupled_modes(nominal.model, 0, 4).frequency_hz
    np.testing.assert_allclose(a[:2], b[:2], rtol=1e-7)  # untouched, to eigen-solver round-off


def test_supports_on_the_plate_add_a_mode_seen_in_impulse_records():
    rig, tr = truth("  base_plate: {mass: 60.75, frequency_hz: 70, damping_ratio: 0.02}\n")
    vr = virtual_rig(rig, tr)
    m = coupled_modes(vr.model, 0, 8)
    plate = [f for f, r in zip(m.frequency_hz, m.rotor_fraction, strict=True)
             if 55 < f < 75 and r < 0.5]
    assert plate, m.frequency_hz
    opts = MeasureOptions(test="impulse", seed=1, duration_s=1.0, sample_rate_hz=2000.0)
    with_plate = impulse_spectrum(measure(rig, tr, opts), "external")
    plain_rig, plain = truth("  {}\n")
    without = impulse_spectrum(measure(plain_rig, plain, opts), "external")
    f_p, a_p = with_plate.peak(plate[0] - 4, plate[0] + 4)
    assert abs(f_p - plate[0]) < 1.5
    _, a_0 = without.peak(plate[0] - 4, plate[0] + 4)
    assert a_p > 3 * a_0  # a peak the nominal rig does not have


def test_unknown_plate_support_is_refused():
    with pytest.raises(InputError, match="truth.base_plate.supports"):
        truth("  base_plate: {frequency_hz: 70, supports: [nope]}\n")
