"""A 1,000-element rotor (issue 23, item 5): the thesis rig with each rotor element cut in 83
(996 elements, 4,036 DOFs in all) builds through the sparse path (Lanczos modes, damped modes
and Campbell in the undamped-mode basis, checked reduced-basis sweeps) and its frequencies
converge to the coarse model's. Timing: benchmarks/bench_build.py."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from rotorcli.cli import app
from rotorcli.config import Rig, load_rig

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
runner = CliRunner()
K = 83  # 12 rotor elements x 83


def refine(rig: Rig, k: int) -> Rig:
    """``rig`` with every element of its first member (the rotor) cut into ``k`` equal ones;
    nodes renamed so that discs, supports, bearings, sensors and unbalance stay in place."""
    r = rig.members[0]
    els = [e.model_copy(update={"length": e.length / k, "repeat": e.repeat * k})
           for e in r.elements]
    names = {f"{r.node_prefix}{i + 1}": f"{r.node_prefix}{1 + i * k}"
             for i in range(r.n_elements + 1)}

    def rn(x: str) -> str:
        return names.get(x, x)

    sensors = rig.sensors.model_copy(update={
        side: [s.model_copy(update={"rotor_node": rn(s.rotor_node)})
               for s in getattr(rig.sensors, side)] for side in ("internal", "external")})
    return rig.model_copy(update={
        "members": [r.model_copy(update={"elements": els}), *rig.members[1:]],
        "discs": [d.model_copy(update={"node": rn(d.node)}) for d in rig.discs],
        "supports": [s.model_copy(update={"node": rn(s.node)}) for s in rig.supports],
        "couplings": [c.model_copy(update={"nodes": (rn(c.nodes[0]), rn(c.nodes[1]))})
                      for c in rig.couplings],
        "magnetic_bearings": [b.model_copy(update={"rotor_node": rn(b.rotor_node)})
                              for b in rig.magnetic_bearings],
        "sensors": sensors,
        "unbalance": [u.model_copy(update={"node": rn(u.node)}) for u in rig.unbalance],
    })


def _rel(a: list[float], b: list[float]) -> float:
    return max(abs(x / y - 1) for x, y in zip(a, b, strict=True))


@pytest.mark.slow
def test_1000_element_rotor_builds(tmp_path, thesis_model_h5):
    rig, _ = load_rig(CONFIGS / "thesis_rig.yaml")
    coarse = thesis_model_h5[1]  # summary(build_model(rig)): conftest's `build --json`
    big = refine(rig, K)
    assert big.members[0].n_elements == 12 * K
    cfg = tmp_path / "big.yaml"
    cfg.write_text(yaml.safe_dump(big.model_dump(mode="json", exclude_none=True),
                                  sort_keys=False))
    out = tmp_path / "big.h5"
    r = runner.invoke(app, ["build", str(cfg), "-o", str(out), "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.output[r.output.index('{"states"'):].splitlines()[0])
    assert s["states"] == 2 * 4 * (12 * K + 1 + 6 + 6)
    for name in ("rotor", "shaft_1"):
        fine = s["members"][name]["natural_frequencies_hz"][:4]
        ref = coarse["members"][name]["natural_frequencies_hz"][:4]
        assert _rel(fine, ref) < 5e-3, (name, fine, ref)
    key = "coupled_natural_frequencies_hz"
    assert _rel(s[key][:5], coarse[key][:5]) < 5e-3
    crit = [c["speed_hz"] for c in s["critical_speeds_hz"]]
    assert _rel(crit, [c["speed_hz"] for c in coarse["critical_speeds_hz"]]) < 5e-3
    assert out.exists()
