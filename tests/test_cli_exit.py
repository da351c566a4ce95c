"""The `rotor` script's exit (rotorcli.cli.leave): the exit handlers run and the output
arrives, the interpreter's teardown is skipped, and the normal exit is kept when a thread is
still working or an HDF5 file is still open."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np

ROTOR = Path(sys.executable).parent / "rotor"


def _python(code: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                          text=True, cwd=cwd, timeout=60)


# an object whose finaliser runs only in the interpreter's teardown
TEARDOWN_MARK = """
    import atexit, sys
    from pathlib import Path
    from rotorcli.cli import leave
    class Mark:
        def __del__(self):
            Path("teardown").write_text("ran")
    kept = Mark()
    atexit.register(lambda: Path("atexit").write_text("ran"))
    print("x" * 100000)  # buffered: a pipe is not a terminal
"""


def test_fast_exit_runs_exit_handlers_delivers_output_and_skips_teardown(tmp_path):
    r = _python(TEARDOWN_MARK + "    leave(3)\n", tmp_path)
    assert r.returncode == 3, r.stderr
    assert len(r.stdout) == 100001
    assert (tmp_path / "atexit").read_text() == "ran"
    assert not (tmp_path / "teardown").exists()  # the teardown was skipped


def test_a_running_thread_keeps_the_normal_exit(tmp_path):
    r = _python(TEARDOWN_MARK + """
    import threading, time
    def work():
        time.sleep(0.3)
        Path("thread").write_text("done")
    threading.Thread(target=work).start()
    leave(0)
    """, tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "thread").read_text() == "done"  # waited for
    assert (tmp_path / "teardown").exists()


def test_an_open_hdf5_file_keeps_the_normal_exit_and_is_complete(tmp_path):
    r = _python(TEARDOWN_MARK + """
    import h5py, numpy as np
    f = h5py.File("open.h5", "w")
    f["x"] = np.arange(1000.0)
    leave(0)
    """, tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "teardown").exists()
    with h5py.File(tmp_path / "open.h5", "r") as f:
        np.testing.assert_array_equal(f["x"][()], np.arange(1000.0))


def test_the_script_keeps_its_exit_codes_and_messages(tmp_path):
    ok = subprocess.run([str(ROTOR), "--version"], capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0 and ok.stdout.startswith("rotor ")
    bad = tmp_path / "rig.yaml"
    bad.write_text("name: [unclosed\n")
    r = subprocess.run([str(ROTOR), "build", str(bad), "-o", str(tmp_path / "m.h5"), "--json"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert str(bad) in r.stderr and "Traceback" not in r.stderr
    assert '"exit_code": 2' in r.stdout.strip().splitlines()[-1]
    assert not (tmp_path / "m.h5").exists()
    usage = subprocess.run([str(ROTOR), "build"], capture_output=True, text=True, timeout=60)
    assert usage.returncode == 2 and "Missing argument" in usage.stderr
