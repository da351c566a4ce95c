"""Shared fixtures: the bundled configs, built once per session."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from rotorcli.threads import DEFAULT_THREADS, apply

# `make test`'s thread policy (its OPENBLAS_NUM_THREADS=1) for a bare `pytest` run too: one
# BLAS thread per process (rotorcli/threads.py), set before the tests load numpy
apply(DEFAULT_THREADS)

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


def _command_once_per_app():
    """typer's CliRunner builds the app's whole command tree (every command's parameters,
    and on use their pydantic coercion) again on each ``invoke``: 12 ms of a 22 ms
    `rotor inspect`. The `rotor` executable builds it once per run; so do the tests, once
    per process and app (the tree holds no per-invocation state: click makes a new context
    for each). Left as typer has it if typer.testing no longer has that name."""
    import typer.testing

    build = getattr(typer.testing, "_get_command", None)
    if build is None:
        return
    built: dict[int, tuple[object, object]] = {}

    def command(app):
        hit = built.get(id(app))
        if hit is None or hit[0] is not app:
            hit = built[id(app)] = (app, build(app))
        return hit[1]

    typer.testing._get_command = command


_command_once_per_app()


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


@pytest.fixture(scope="session")
def thesis_model_h5(tmp_path_factory) -> tuple[Path, dict]:
    """configs/thesis_rig.yaml through `rotor build --json`, once per session (per xdist
    worker): (the model artifact, the build's JSON summary). The file is shared: read it, or
    :func:`thesis_model_copy` it to a folder a test writes into."""
    from typer.testing import CliRunner

    from rotorcli.cli import app

    out = tmp_path_factory.mktemp("thesis_build") / "model.h5"
    r = CliRunner().invoke(app, ["build", str(CONFIGS / "thesis_rig.yaml"), "-o", str(out),
                                 "--json"])
    assert r.exit_code == 0, r.output
    return out, json.loads(r.output[r.output.index('{"states"'):].splitlines()[0])


@pytest.fixture(scope="session")
def thesis_pd_h5(tmp_path_factory, thesis_model_h5) -> tuple[Path, dict]:
    """`rotor synth pd --json` (default options) on :func:`thesis_model_h5`, once per session:
    (the controller artifact, the JSON summary). Shared: read it, do not write beside it."""
    from typer.testing import CliRunner

    from rotorcli.cli import app

    out = tmp_path_factory.mktemp("thesis_pd") / "pd.h5"
    r = CliRunner().invoke(app, ["synth", "pd", str(thesis_model_h5[0]), "-o", str(out),
                                 "--json"])
    assert r.exit_code == 0, r.output
    return out, json.loads(r.output.strip().splitlines()[-1])


def write_model_artifact(path: Path, text: str, model, speed_range_hz=(0.0, 100.0)) -> Path:
    """A model artifact of ``model`` with its config ``text``, as `rotor build` writes its
    model part (no modes, Campbell or responses), over ``speed_range_hz``; returns ``path``."""
    from rotorcli.artifacts import atomic_h5, provenance, write_text
    from rotorcli.fe.model_io import save_model

    with atomic_h5(path, "rotor-model", 1, provenance(text)) as f:
        write_text(f, "config", text)
        save_model(f, model)
        f.attrs["speed_min_hz"], f.attrs["speed_max_hz"] = map(float, speed_range_hz)
    return path


def python_stdout(code: str) -> str:
    """The stripped stdout of ``code`` run by this interpreter in a fresh process (what a
    new command starts from: nothing imported yet)."""
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True).stdout.strip()


def thesis_model_copy(thesis_model_h5: tuple[Path, dict], folder: Path) -> Path:
    """The session's thesis-rig model artifact copied to ``folder``/model.h5 (byte for byte:
    the same build); returns that path."""
    dst = folder / "model.h5"
    shutil.copyfile(thesis_model_h5[0], dst)
    return dst


@pytest.fixture(autouse=True)
def _no_global_matplotlib_state():
    """No test leaves figures open (matplotlib's global state)."""
    yield
    import matplotlib.pyplot as plt

    plt.close("all")
