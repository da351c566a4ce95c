"""The `rotor` command's import hook (rotorcli/cli/startup.py): SciPy keeps its docstrings as
written, records its capability tables as before, computes the same, its copy of numpy's
namespace holds the same names without importing numpy's unused submodules, and the hook is
the command's only (a library import leaves SciPy alone). Each check runs in a fresh
interpreter, since this one has SciPy loaded already."""

from __future__ import annotations

import json
import subprocess
import sys

NOTE = "Array API Standard Support"
BATCH_NOTE = '"batch" dimensions prepended to the core shape'
#: numpy's submodules that neither scipy.signal nor scipy.linalg uses
UNUSED = ("numpy.f2py", "numpy.testing")

PROBE = """
import json, sys
from rotorcli.cli.startup import PlainDoc, _Finder, light_scipy_import
mode = sys.argv[1]
if mode == "hook":
    assert light_scipy_import()
elif mode == "run":
    from rotorcli.cli import run
    assert run(["--version"]) == 0
elif mode == "library":
    import rotorcli.synth  # noqa: F401
import scipy.signal
import scipy.linalg
import scipy._lib._array_api as a
import scipy._lib._util as u
import scipy._lib.array_api_compat.numpy as c
unused = [m for m in sys.argv[2:] if m in sys.modules]
names = {n: type(getattr(c, n)).__name__ + ":" + str(getattr(getattr(c, n), "__name__", ""))
         for n in c.__all__}
print(json.dumps({
    "unused": unused,
    "names": names,
    "testing": c.testing is sys.modules["numpy.testing"],
    "solve_triangular": scipy.linalg.solve_triangular.__doc__,
    "util_plain": u.FunctionDoc is PlainDoc,
    "doc": scipy.signal.convolve.__doc__,
    "table": len(a.xp_capabilities_table),
    "plain": a.FunctionDoc is PlainDoc,
    "finders": sum(isinstance(f, _Finder) for f in sys.meta_path),
    "again": light_scipy_import(),
    "value": scipy.signal.convolve([1.0, 2.0, 3.0], [0.0, 1.0, 0.5]).tolist(),
    "source": "def xp_capabilities" in a.__loader__.get_source(a.__name__),
}))
"""


def _probe(mode: str) -> dict:
    out = subprocess.run([sys.executable, "-c", PROBE, mode, *UNUSED], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_hook_keeps_docstrings_tables_and_results():
    plain, hooked = _probe("none"), _probe("hook")
    assert not plain["plain"] and hooked["plain"]
    # SciPy's own decoration appends the note; the hook keeps the docstring as written
    assert NOTE in plain["doc"] and NOTE not in hooked["doc"]
    # and the batch note of scipy._lib._util's _apply_over_batch (scipy.linalg)
    assert BATCH_NOTE in plain["solve_triangular"] and BATCH_NOTE not in hooked["solve_triangular"]
    assert hooked["solve_triangular"].startswith(plain["solve_triangular"].split("\n", 1)[0])
    assert hooked["util_plain"] and not plain["util_plain"]
    first = hooked["doc"].splitlines()[0]
    assert first == plain["doc"].splitlines()[0] == "Convolve two N-dimensional arrays."
    assert "Parameters" in hooked["doc"] and "Returns" in hooked["doc"]
    # every decorated function is still registered in SciPy's capability table
    assert hooked["table"] == plain["table"] > 100
    assert hooked["value"] == plain["value"] == [0.0, 1.0, 2.5, 4.0, 1.5]
    assert hooked["source"] and plain["source"]  # the wrapped loader still reads the source
    # the finder removed itself after its one import; a second call does nothing
    assert hooked["finders"] == 0 and hooked["again"] is False


def test_numpy_namespace_copy_same_names_without_the_unused_submodules():
    """scipy's copy of numpy's namespace (array_api_compat.numpy) holds the same names, each
    the same kind of object; with the hook numpy's unused submodules stay unimported until
    a name asks for one (``c.testing`` imports numpy.testing and is it)."""
    plain, hooked = _probe("none"), _probe("hook")
    assert plain["unused"] == list(UNUSED)
    assert hooked["unused"] == []
    assert hooked["names"] == plain["names"] and len(plain["names"]) > 300
    assert hooked["names"]["testing"] == "module:numpy.testing"
    assert hooked["testing"] and plain["testing"]


def test_the_command_installs_it_and_a_library_import_does_not():
    assert _probe("run")["plain"]
    lib = _probe("library")
    assert not lib["plain"] and NOTE in lib["doc"] and lib["unused"] == list(UNUSED)


def test_plain_doc_as_the_decorator_uses_it():
    """The decorators append their notes to doc['Notes'] (scipy._lib._array_api's
    xp_capabilities) or doc['Extended Summary'] (scipy._lib._util's _apply_over_batch), look
    for an 'rng' entry in doc['Parameters'] (_transition_to_rng) and keep str(doc) after its
    first line break."""
    from rotorcli.cli.startup import PlainDoc

    def f():
        """Sum it.

        Returns
        -------
        float
        """

    doc = PlainDoc(f)
    doc["Notes"].append("a note")
    doc["Extended Summary"].append("a batch note")
    assert "rng" not in [p.name for p in doc["Parameters"]]
    kept = str(doc).split("\n", 1)[1].lstrip(" \n")
    assert kept == f.__doc__
    assert str(PlainDoc(lambda: None)).split("\n", 1)[1] == ""


def test_lazy_clone_leaves_other_modules_and_signatures_to_scipy():
    """Another module, or a call with arguments the copy does not know (a later SciPy's
    helper with options), goes to SciPy's own clone_module unchanged."""
    from rotorcli.cli.startup import _lazy_clone

    calls = []

    def inner(mod_name, globals_, *args, **kwargs):
        calls.append((mod_name, args, kwargs))
        return ["x"]

    clone = _lazy_clone(inner)
    assert clone("cupy", {}) == ["x"]
    assert clone("numpy", {}, "extra") == ["x"]
    assert clone("numpy", {}, exclude=("ma",)) == ["x"]
    assert calls == [("cupy", (), {}), ("numpy", ("extra",), {}),
                     ("numpy", (), {"exclude": ("ma",)})]
    g: dict = {}
    names = clone("numpy", g)  # the copy itself: numpy's public names, inner not called
    assert len(calls) == 3 and "ndarray" in names and g["ndarray"] is __import__("numpy").ndarray
