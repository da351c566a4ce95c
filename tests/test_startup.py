"""The `rotor` command's import hook (rotorcli/cli/startup.py): SciPy keeps its docstrings as
written, records its capability tables as before, computes the same, and the hook is the
command's only (a library import leaves SciPy alone). Each check runs in a fresh interpreter,
since this one has SciPy loaded already."""

from __future__ import annotations

import json
import subprocess
import sys

NOTE = "Array API Standard Support"

PROBE = """
import json, sys
from rotorcli.cli.startup import PlainDoc, _Finder, plain_scipy_docstrings
mode = sys.argv[1]
if mode == "hook":
    assert plain_scipy_docstrings()
elif mode == "run":
    from rotorcli.cli import run
    assert run(["--version"]) == 0
elif mode == "library":
    import rotorcli.synth  # noqa: F401
import scipy.signal
import scipy._lib._array_api as a
print(json.dumps({
    "doc": scipy.signal.convolve.__doc__,
    "table": len(a.xp_capabilities_table),
    "plain": a.FunctionDoc is PlainDoc,
    "finders": sum(isinstance(f, _Finder) for f in sys.meta_path),
    "again": plain_scipy_docstrings(),
    "value": scipy.signal.convolve([1.0, 2.0, 3.0], [0.0, 1.0, 0.5]).tolist(),
    "source": "def xp_capabilities" in a.__loader__.get_source(a.__name__),
}))
"""


def _probe(mode: str) -> dict:
    out = subprocess.run([sys.executable, "-c", PROBE, mode], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_hook_keeps_docstrings_tables_and_results():
    plain, hooked = _probe("none"), _probe("hook")
    assert not plain["plain"] and hooked["plain"]
    # SciPy's own decoration appends the note; the hook keeps the docstring as written
    assert NOTE in plain["doc"] and NOTE not in hooked["doc"]
    first = hooked["doc"].splitlines()[0]
    assert first == plain["doc"].splitlines()[0] == "Convolve two N-dimensional arrays."
    assert "Parameters" in hooked["doc"] and "Returns" in hooked["doc"]
    # every decorated function is still registered in SciPy's capability table
    assert hooked["table"] == plain["table"] > 100
    assert hooked["value"] == plain["value"] == [0.0, 1.0, 2.5, 4.0, 1.5]
    assert hooked["source"] and plain["source"]  # the wrapped loader still reads the source
    # the finder removed itself after its one import; a second call does nothing
    assert hooked["finders"] == 0 and hooked["again"] is False


def test_the_command_installs_it_and_a_library_import_does_not():
    assert _probe("run")["plain"]
    lib = _probe("library")
    assert not lib["plain"] and NOTE in lib["doc"]


def test_plain_doc_as_the_decorator_uses_it():
    """The decorator appends its note to doc['Notes'] and keeps str(doc) after its first line
    break (scipy._lib._array_api.xp_capabilities)."""
    from rotorcli.cli.startup import PlainDoc

    def f():
        """Sum it.

        Returns
        -------
        float
        """

    doc = PlainDoc(f)
    doc["Notes"].append("a note")
    kept = str(doc).split("\n", 1)[1].lstrip(" \n")
    assert kept == f.__doc__
    assert str(PlainDoc(lambda: None)).split("\n", 1)[1] == ""
