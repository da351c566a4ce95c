"""Output paths are checked before a stage computes (issue 23): a folder that is a file or
cannot be written, an existing folder, a trailing '/', a name longer than NAME_MAX, an
output equal to one of the stage's inputs: exit 2 with a message naming the option and the
path, nothing computed, nothing written. A write that fails (disk full, file too large) is a
clean exit 2: the temporary removed, the previous artifact byte-identical, no traceback and no
h5py crash at exit."""

from __future__ import annotations

import errno
import hashlib
import os
import re
import resource
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from test_cli_build import GOOD
from typer.testing import CliRunner

from rotorcli.cli import app

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()

TINY = GOOD  # the small rig of test_cli_build: rotor, shaft, bearing, both sensor sets


def _run(args: list):
    return runner.invoke(app, [str(a) for a in args])


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


@pytest.fixture
def cfg(tmp_path) -> Path:
    p = tmp_path / "tiny.yaml"
    p.write_text(TINY)
    return p


@pytest.fixture
def no_compute(monkeypatch):
    """The build must not start: a refused output is refused before the computation."""
    import rotorcli.build

    def computed(*args, **kwargs):
        raise AssertionError("the model was built before the output path was checked")

    monkeypatch.setattr(rotorcli.build, "build_model", computed)


def _flat(text: str) -> str:
    """The output with the usage-error panel's frame and line wrapping removed."""
    return " ".join(re.sub("[│╭╮╰╯─]", " ", text).split())


def _usage_refused(r) -> None:
    """Refused while parsing -o (exit 2, click's usage error naming the option)."""
    assert r.exit_code == 2, r.output
    out = _flat(r.output)
    assert "'-o' / '--output'" in out and "names a folder" in out, r.output


def _refused(r, option: str, path: str, why: str) -> None:
    assert r.exit_code == 2, r.output
    assert f"error: {option}: {path}: " in r.output, r.output
    assert why in r.output, r.output
    assert "Traceback" not in r.output


# ------------------------------------------------------------------------------------------
# refused before computing


def test_folder_is_a_regular_file(cfg, tmp_path, no_compute):
    """Unwritable even for root: the output's folder is a regular file (and one level up)."""
    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    for out, why in ((afile / "x.h5", f"its folder {afile} is a file, not a folder"),
                     (afile / "sub" / "x.h5", f"{afile} is a file, not a folder")):
        r = _run(["build", cfg, "-o", out, "--json"])
        _refused(r, "-o/--output", str(out), why)
        assert '"exit_code": 2' in r.stdout.splitlines()[-1]
    assert afile.read_text() == "not a folder"


def test_folder_where_no_file_can_be_created(cfg, no_compute):
    """/proc refuses new files to root too: the probe temporary is what finds out."""
    out = Path("/proc/rotor-test-output.h5")
    _refused(_run(["build", cfg, "-o", out]), "-o/--output", str(out),
             "no file can be created in the folder /proc")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a 0555 folder regardless")
def test_read_only_folder(cfg, tmp_path, no_compute):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        _refused(_run(["build", cfg, "-o", ro / "x.h5"]), "-o/--output", str(ro / "x.h5"),
                 f"no file can be created in the folder {ro} (Permission denied)")
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)


def test_existing_folder(cfg, tmp_path, no_compute):
    d = tmp_path / "results"
    d.mkdir()
    (d / "keep.txt").write_text("x")
    _refused(_run(["build", cfg, "-o", d]), "-o/--output", str(d), "is an existing folder")
    assert sorted(p.name for p in d.iterdir()) == ["keep.txt"]


def test_trailing_slash_names_a_folder(cfg, tmp_path, no_compute):
    """`-o newdir/` used to write a FILE named newdir: refused as a folder, for a folder that
    exists or not, and nothing is created."""
    for out in (f"{tmp_path}/newdir/", f"{tmp_path}/newdir/.", f"{tmp_path}/"):
        _usage_refused(_run(["build", cfg, "-o", out]))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.yaml"]


def test_name_longer_than_name_max(cfg, tmp_path, no_compute):
    out = tmp_path / ("n" * 297 + ".h5")
    _refused(_run(["build", cfg, "-o", out]), "-o/--output", str(out),
             "the file name is 300 bytes long; file names are limited to 255 bytes")


def test_name_of_255_bytes_is_written(cfg, tmp_path):
    """A name that fits is written; its temporary's name is cut to fit as well."""
    ok = tmp_path / ("n" * 252 + ".h5")
    r = _run(["build", cfg, "-o", ok])
    assert r.exit_code == 0, r.output
    assert ok.is_file() and _hidden(tmp_path) == []


def test_output_equal_to_an_input(cfg, tmp_path, no_compute):
    """`build self.yaml -o self.yaml` replaced the YAML with the artifact: refused, also
    when spelled differently or through a hard link; the YAML is untouched."""
    before = cfg.read_bytes()
    link = tmp_path / "link.yaml"
    os.link(cfg, link)
    for out in (cfg, tmp_path / "." / cfg.name, link):
        _refused(_run(["build", cfg, "-o", out]), "-o/--output", str(out),
                 f"is also an input of this command ({cfg})")
    assert cfg.read_bytes() == before


def test_device_is_not_an_output(cfg, no_compute):
    _refused(_run(["build", cfg, "-o", "/dev/null"]), "-o/--output", "/dev/null",
             "is not a regular file")


# every stage that writes checks its output first (the inputs need not even exist: the
# output is refused before anything is read)
STAGES = {
    "build": ["build", "{cfg}", "-o", "{out}.h5"],
    "campbell": ["campbell", "m.h5", "-o", "{out}.png"],
    "reduce": ["reduce", "m.h5", "-o", "{out}.h5"],
    "measure": ["measure", "t.yaml", "--test", "prbs", "-o", "{out}.h5"],
    "import-csv": ["import-csv", "log.csv", "--test", "prbs", "-o", "{out}.h5"],
    "identify": ["identify", "m.h5", "r.h5", "-o", "{out}.h5"],
    "bias-study": ["bias-study", "t.yaml", "-o", "{out}.h5"],
    "balance": ["balance", "r.h5", "-o", "{out}.h5"],
    "diagnose": ["diagnose", "m.h5", "r.h5", "-o", "{out}.h5"],
    "synth-pd": ["synth", "pd", "m.h5", "-o", "{out}.h5"],
    "synth-hinf": ["synth", "hinf", "m.h5", "-o", "{out}.h5"],
    "synth-mixsyn": ["synth", "mixsyn", "m.h5", "-o", "{out}.h5"],
    "rundown": ["rundown", "m.h5", "-o", "{out}.h5"],
    "compare": ["compare", "r.h5", "-o", "{out}.png"],
    "metrics": ["metrics", "{dir}", "-o", "{out}.json"],
    "report": ["report", "{dir}", "-o", "{out}.html"],
}


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_every_stage_checks_its_output_first(stage, cfg, tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    args = [a.format(cfg=cfg, out=afile / "out", dir=tmp_path) for a in STAGES[stage]]
    out = args[args.index("-o") + 1]
    _refused(_run(args), "-o/--output", out, f"its folder {afile} is a file, not a folder")
    args[args.index("-o") + 1] = f"{tmp_path}/newdir/"
    _usage_refused(_run(args))
    assert not (tmp_path / "newdir").exists()


def test_figures_outdir_checked_first(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    r = _run(["figures", "m.h5", "-d", afile])
    _refused(r, "-d/--outdir", str(afile), "is a file, not a folder")


def test_identify_checks_its_siblings_and_failed_names(tmp_path):
    """identify writes <stem>.reduced.h5 and <stem>.fit.png (or the .failed names) beside
    -o: a sibling that is a folder is refused before the fit."""
    (tmp_path / "identified.reduced.failed.h5").mkdir()
    out = tmp_path / "identified.h5"
    r = _run(["identify", "m.h5", "r.h5", "-o", out])
    _refused(r, "-o/--output", str(tmp_path / "identified.reduced.failed.h5"),
             "is an existing folder")


# ------------------------------------------------------------------------------------------
# a write that fails


@pytest.fixture
def good(cfg, tmp_path) -> Path:
    out = tmp_path / "model.h5"
    r = _run(["build", cfg, "-o", out])
    assert r.exit_code == 0, r.output
    return out


def test_disk_full_during_the_hdf5_write(cfg, good, monkeypatch):
    """ENOSPC while the artifact reaches the disk (half of it written): exit 2 'cannot
    write ...: No space left on device', the previous artifact byte-identical, no temporary."""
    import rotorcli.artifacts

    before = _sha(good)
    seen = []

    def full(path, data):
        seen.append(Path(path))
        Path(path).write_bytes(data[: len(data) // 2])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(rotorcli.artifacts, "write_bytes", full)
    r = _run(["build", cfg, "-o", good, "--json"])
    assert r.exit_code == 2, r.output
    msg = f"cannot write {good}: No space left on device; {good} left unchanged"
    assert f"error: {msg}" in r.output and r.exception is not None
    assert '"exit_code": 2' in r.stdout.splitlines()[-1]
    assert seen and seen[0].parent == good.parent and seen[0].name.startswith(".model.h5.")
    assert _sha(good) == before and _hidden(good.parent) == []


def test_disk_full_during_a_png_write(good, monkeypatch):
    import matplotlib.figure

    png = good.with_suffix(".campbell.png")
    r = _run(["campbell", good, "-o", png])
    assert r.exit_code == 0, r.output
    before = _sha(png)

    def full(self, fname, *args, **kwargs):
        Path(fname).write_bytes(b"\x89PNG half")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", full)
    r = _run(["campbell", good, "-o", png])
    assert r.exit_code == 2, r.output
    assert f"cannot write {png}: No space left on device; {png} left unchanged" in r.output
    assert _sha(png) == before and _hidden(png.parent) == []


def _limit_file_size():
    """A real write failure from the kernel: files may not grow past 64 kB (EFBIG)."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (65536, 65536))


def test_real_write_failure_no_traceback_no_crash(cfg, good, tmp_path):
    """The write fails in the operating system (not a monkeypatch): the HDF5 file is built
    in memory, so h5py never holds a half-flushed file (it used to print an OSError
    traceback and then crash at exit: signal 11, exit 139)."""
    before = _sha(good)
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    p = subprocess.run([str(Path(sys.executable).parent / "rotor"), "build", str(cfg), "-o",
                        str(good)], capture_output=True, text=True, env=env, timeout=120,
                       preexec_fn=_limit_file_size, cwd=tmp_path)
    assert p.returncode == 2, (p.returncode, p.stderr[-2000:])
    assert f"error: cannot write {good}: File too large; {good} left unchanged" in p.stderr
    assert "Traceback" not in p.stderr
    assert _sha(good) == before and _hidden(tmp_path) == []
