"""Shared fixtures: the bundled configs, built once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


@pytest.fixture(scope="session")
def case_study():
    from rotorcli.config import load_rig
    from rotorcli.fe.assembly import assemble

    rig, _ = load_rig(CONFIGS / "case_study.yaml")
    return rig, assemble(rig)


@pytest.fixture(scope="session")
def thesis_rig():
    from rotorcli.config import load_rig
    from rotorcli.fe.assembly import assemble

    rig, _ = load_rig(CONFIGS / "thesis_rig.yaml")
    return rig, assemble(rig)


@pytest.fixture(autouse=True)
def _no_global_matplotlib_state():
    """No test leaves figures open (matplotlib's global state)."""
    yield
    import matplotlib.pyplot as plt

    plt.close("all")
