"""Two stages writing the same output at once (issue 23): each writes its own temporary
(named with its pid) and renames it over the target, so the last writer wins with one
complete, valid artifact, never a mix; neither removes the other's temporary."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import time
from pathlib import Path

from test_output_paths import TINY

from rotorcli.artifacts import Artifact, atomic_path, remove_stale_temporaries
from rotorcli.fe.model_io import load_model

ROTOR = str(Path(sys.executable).parent / "rotor")
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"}


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def test_two_builds_of_the_same_output(tmp_path):
    """Two `rotor build` of two configs (one disc mass apart) to the same -o, started
    together, three rounds: the file is always one writer's complete model (its stored
    config hashes to its config_sha256 and is one of the two, its matrices load)."""
    cfgs = {}
    for name, mass in (("a", "2.0"), ("b", "2.5")):
        p = tmp_path / f"{name}.yaml"
        p.write_text(TINY.replace("mass: 2.0,", f"mass: {mass},"))
        cfgs[_sha256(p.read_bytes())] = p
    out = tmp_path / "model.h5"
    winners = set()
    for _ in range(3):
        procs = [subprocess.Popen([ROTOR, "build", str(c), "-o", str(out)], env=ENV,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
                 for c in cfgs.values()]
        errs = [p.communicate(timeout=120)[1] for p in procs]
        assert [p.returncode for p in procs] == [0, 0], errs
        with Artifact(out, "rotor-model") as art:
            attrs = art.attrs()
            text = art.text("config")
            model = load_model(art)
        sha = attrs["config_sha256"]
        assert sha in cfgs and _sha256(text.encode()) == sha
        assert str(cfgs[sha]) in attrs["command"]
        disc = 2.5 if cfgs[sha].name == "b.yaml" else 2.0
        assert f"mass: {disc}," in text and model.n_dof > 0
        winners.add(cfgs[sha].name)
        assert sorted(p.name for p in tmp_path.iterdir()) == ["a.yaml", "b.yaml", "model.h5"]
    assert winners <= {"a.yaml", "b.yaml"}


def test_interleaved_writers_last_rename_wins(tmp_path):
    target = tmp_path / "x.json"
    target.write_text("old")
    with atomic_path(target) as ta:
        ta.write_text("first writer")
        with atomic_path(target) as tb:  # a second writer starts before the first ends
            tb.write_text("second writer")
            assert ta.is_file() and tb.is_file() and ta != tb  # neither removed the other's
        assert target.read_text() == "second writer"
    assert target.read_text() == "first writer"  # renamed last: it wins, whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.json"]


def test_only_dead_writers_temporaries_are_removed(tmp_path):
    """A temporary is stale when its pid is gone, or when the process now holding that pid
    started after the temporary was last written (a reused pid); a live writer's is kept."""
    target = tmp_path / "model.h5"
    sleeper = subprocess.Popen(["sleep", "30"])
    try:
        time.sleep(0.05)
        dead = subprocess.Popen(["true"])
        dead.wait()
        names = {
            "live": f".model.h5.{sleeper.pid}.abcdefgh.tmp",
            "dead": f".model.h5.{dead.pid}.abcdefgh.tmp",
            "reused": f".model.h5.{sleeper.pid}.reusedpi.tmp",
            "other_target": f".model.h5.old.{dead.pid}.abcdefgh.tmp",
            "not_ours": f".model.h5.{dead.pid}.tmp",
        }
        for n in names.values():
            (tmp_path / n).write_text("partial")
        hour_ago = time.time() - 3600  # written before `sleep` started: not its writer
        os.utime(tmp_path / names["reused"], (hour_ago, hour_ago))
        removed = remove_stale_temporaries(target)
        assert sorted(p.name for p in removed) == sorted([names["dead"], names["reused"]])
        left = sorted(p.name for p in tmp_path.iterdir())
        assert left == sorted([names["live"], names["other_target"], names["not_ours"]])
    finally:
        sleeper.kill()
        sleeper.wait()
