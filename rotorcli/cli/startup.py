"""What a `rotor` command does about the start-up cost of the libraries it imports.

SciPy 1.17 rewrites the docstring of every function it tags with its Array API support
table (``scipy._lib._array_api.xp_capabilities``) while its modules are imported: each
docstring is parsed into sections (``scipy._lib._docscrape.FunctionDoc``), the table is
appended and the text is rendered again. Importing scipy.linalg, scipy.sparse,
scipy.interpolate, scipy.optimize and scipy.signal parses about 300 docstrings that way:
0.2-0.3 s of a stage's start-up on two cores, serial, before any computation (the
`rotor synth hinf` command pays it for its FRD margins, see docs/performance.md).

A command has no use for those notes. :func:`plain_scipy_docstrings` installs an import
hook that, when SciPy loads ``scipy._lib._array_api``, gives its decorator a stand-in for
``FunctionDoc`` that returns each docstring as it was written. The decorator still records
each function's capabilities; only the appended note is gone. Nothing numeric is touched.
A SciPy without that module or that name is left as it is.

Only the `rotor` command installs the hook (:func:`rotorcli.cli.run`); importing
:mod:`rotorcli` as a library leaves SciPy alone.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import sys
from types import ModuleType

#: the SciPy module whose ``FunctionDoc`` the hook replaces
ARRAY_API_MODULE = "scipy._lib._array_api"


class PlainDoc:
    """Stand-in for SciPy's ``FunctionDoc(f)`` inside ``xp_capabilities``: every section
    reads as an empty list (the note appended to ``'Notes'`` is dropped) and ``str`` gives
    a signature line, then ``f``'s own docstring, which the decorator keeps after the first
    line break."""

    def __init__(self, func: object) -> None:
        self._doc = getattr(func, "__doc__", None) or ""

    def __getitem__(self, section: str) -> list[str]:
        return []

    def __str__(self) -> str:
        return "\n" + self._doc


def _swap_function_doc(module: ModuleType) -> None:
    """Give ``module`` (``scipy._lib._array_api``, just executed) :class:`PlainDoc` in
    place of ``FunctionDoc``, if it has that name."""
    if hasattr(module, "FunctionDoc"):
        module.FunctionDoc = PlainDoc


class _Loader(importlib.abc.Loader):
    """Wraps the loader SciPy's module would have had: executes it, then swaps the name."""

    def __init__(self, inner: importlib.abc.Loader) -> None:
        self._inner = inner

    def create_module(self, spec):
        return self._inner.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        self._inner.exec_module(module)
        _swap_function_doc(module)

    def __getattr__(self, name: str):
        # the rest of the loader's interface (get_source, get_filename, is_package...)
        return getattr(self._inner, name)


class _Finder(importlib.abc.MetaPathFinder):
    """Finds ``scipy._lib._array_api`` through the other finders, once, and wraps its
    loader; any other module is left to them. Removes itself after that one import."""

    def find_spec(self, name, path, target=None):
        if name != ARRAY_API_MODULE:
            return None
        _remove_hook()
        spec = importlib.machinery.PathFinder.find_spec(name, path, target)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        spec.loader = _Loader(spec.loader)
        return spec


def _remove_hook() -> None:
    sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _Finder)]


def plain_scipy_docstrings() -> bool:
    """Install the hook (once) so that SciPy's import keeps its docstrings as written.

    Returns False, doing nothing, when ``scipy._lib._array_api`` is already imported
    (its decorations have run by then)."""
    if ARRAY_API_MODULE in sys.modules:
        return False
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())
    return True
