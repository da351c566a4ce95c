"""What a `rotor` command does about the start-up cost of the libraries it imports.

Importing SciPy 1.17 does two kinds of work a command has no use for, serial, before any
computation (the `rotor synth hinf` command pays both for its FRD margins and its design,
see docs/performance.md):

- **Docstring notes.** Three decorators rewrite the docstrings of the functions they wrap
  while SciPy's modules are imported: each docstring is parsed into sections
  (``scipy._lib._docscrape.FunctionDoc``), a note is added and the text is rendered again.
  ``scipy._lib._array_api.xp_capabilities`` appends the Array API support table (about 300
  functions across scipy.linalg, sparse, interpolate, optimize and signal); in
  ``scipy._lib._util``, ``_apply_over_batch`` appends a note on batched arguments to most of
  scipy.linalg's functions and ``_transition_to_rng`` rewrites the ``rng`` parameter's
  description. 0.2-0.3 s on two cores.
- **Numpy's lazy submodules.** SciPy's vendored array-API layer copies numpy's namespace
  into its own (``scipy._lib.array_api_compat._internal.clone_module("numpy", ...)``), and
  the copy (``from numpy import *``, then ``getattr`` of every name in ``dir(numpy)``)
  imports each of numpy's lazily loaded submodules: numpy.f2py, numpy.testing (and
  unittest), numpy.polynomial... which a command never uses. About 0.05 s.

:func:`light_scipy_import` installs an import hook that, as SciPy loads each module of
:data:`PATCHES`, patches it once it has run:

- ``scipy._lib._array_api`` and ``scipy._lib._util`` get a stand-in for ``FunctionDoc``
  (:class:`PlainDoc`) that returns each docstring as it was written. The decorators still
  record each function's capabilities and still wrap the functions; only the added notes
  are gone.
- ``scipy._lib.array_api_compat._internal``'s ``clone_module`` copies numpy's namespace
  without importing a submodule numpy has not imported yet (:func:`_lazy_clone`): such a
  name is in the copy's ``__all__`` and is resolved from numpy, importing it, the first
  time it is asked for (a module ``__getattr__``).

Nothing numeric is touched. A SciPy without those modules or names is left as it is.

Only the `rotor` command installs the hook (:func:`rotorcli.cli.run`); importing
:mod:`rotorcli` as a library leaves SciPy alone.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
from collections.abc import Callable
from types import ModuleType

#: the SciPy module whose ``xp_capabilities`` appends the Array API support notes
ARRAY_API_MODULE = "scipy._lib._array_api"
#: SciPy's vendored array-API layer's helpers (``clone_module``)
COMPAT_INTERNAL_MODULE = "scipy._lib.array_api_compat._internal"


class PlainDoc:
    """Stand-in for SciPy's ``FunctionDoc(f)`` inside its decorators: every section reads as
    a fresh empty list (a note appended to ``'Notes'`` or ``'Extended Summary'`` is
    dropped; no ``'Parameters'`` entry is found to rewrite) and ``str`` gives a signature
    line, then ``f``'s own docstring, which the decorators keep after the first line
    break."""

    def __init__(self, func: object) -> None:
        self._doc = getattr(func, "__doc__", None) or ""

    def __getitem__(self, section: str) -> list[str]:
        return []

    def __str__(self) -> str:
        return "\n" + self._doc


def _swap_function_doc(module: ModuleType) -> None:
    """Give ``module`` (just executed) :class:`PlainDoc` in place of ``FunctionDoc``, if it
    has that name."""
    if hasattr(module, "FunctionDoc"):
        module.FunctionDoc = PlainDoc


def _lazy_clone(inner: Callable[..., list[str]]) -> Callable[..., list[str]]:
    """``clone_module(mod_name, globals_)`` (copies a module's public names into
    ``globals_``, returns them) that, for numpy, leaves out each name that is a submodule
    numpy has not imported yet and gives ``globals_`` a module ``__getattr__`` resolving
    those names from numpy when first asked for; every other name is copied as ``inner``
    copies it (what it holds, or what ``getattr`` gives), and the names returned are the
    same. Any other module, or a call with more arguments than (mod_name, globals_) (a
    SciPy whose helper has grown options): ``inner``."""

    def clone_module(mod_name: str, globals_: dict, *args, **kwargs) -> list[str]:
        if mod_name != "numpy" or args or kwargs:  # another module, or another signature
            return inner(mod_name, globals_, *args, **kwargs)
        mod = importlib.import_module(mod_name)
        star = list(mod.__all__)  # what ``from numpy import *`` takes
        names = dict.fromkeys([*star, *(n for n in dir(mod) if not n.startswith("_"))])
        objs: dict[str, object] = {}
        exec("", objs)  # noqa: S102 - the copy starts as inner's does: exec's __builtins__
        deferred: set[str] = set()
        for n in names:
            if n in mod.__dict__:
                objs[n] = mod.__dict__[n]
            elif (f"numpy.{n}" not in sys.modules
                  and importlib.util.find_spec(f"numpy.{n}") is not None):
                deferred.add(n)
            elif n in star or hasattr(mod, n):
                objs[n] = getattr(mod, n)

        def __getattr__(name: str) -> object:  # noqa: N807 - a module's __getattr__
            if name not in deferred:
                raise AttributeError(f"module {globals_.get('__name__')!r} has no "
                                     f"attribute {name!r}")
            value = globals_[name] = getattr(mod, name)
            return value

        globals_.update(objs)
        if deferred:
            globals_["__getattr__"] = __getattr__
        return [*objs, *(n for n in names if n in deferred)]

    return clone_module


def _wrap_clone_module(module: ModuleType) -> None:
    """Give ``module`` (``scipy._lib.array_api_compat._internal``, just executed) the
    :func:`_lazy_clone` of its ``clone_module``, if it has that name."""
    inner = getattr(module, "clone_module", None)
    if callable(inner):
        module.clone_module = _lazy_clone(inner)


#: module -> what is done to it right after it has been executed
PATCHES: dict[str, Callable[[ModuleType], None]] = {
    ARRAY_API_MODULE: _swap_function_doc,
    "scipy._lib._util": _swap_function_doc,
    COMPAT_INTERNAL_MODULE: _wrap_clone_module,
}


class _Loader(importlib.abc.Loader):
    """Wraps the loader SciPy's module would have had: executes it, then patches it."""

    def __init__(self, inner: importlib.abc.Loader, patch: Callable[[ModuleType], None]
                 ) -> None:
        self._inner = inner
        self._patch = patch

    def create_module(self, spec):
        return self._inner.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        self._inner.exec_module(module)
        self._patch(module)

    def __getattr__(self, name: str):
        # the rest of the loader's interface (get_source, get_filename, is_package...)
        return getattr(self._inner, name)


class _Finder(importlib.abc.MetaPathFinder):
    """Finds each module of :data:`PATCHES` through the other finders, once, and wraps its
    loader; any other module is left to them. Removes itself after the last of them."""

    def __init__(self) -> None:
        self._left = set(PATCHES)

    def find_spec(self, name, path, target=None):
        if name not in self._left:
            return None
        self._left.discard(name)
        if not self._left:
            _remove_hook()
        spec = importlib.machinery.PathFinder.find_spec(name, path, target)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        spec.loader = _Loader(spec.loader, PATCHES[name])
        return spec


def _remove_hook() -> None:
    sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _Finder)]


def light_scipy_import() -> bool:
    """Install the hook (once) so that SciPy's import keeps its docstrings as written and
    leaves numpy's unused submodules unimported.

    Returns False, doing nothing, when one of :data:`PATCHES` is already imported (SciPy's
    decorations and its copy of numpy's namespace have run by then)."""
    if PATCHES.keys() & sys.modules.keys():
        return False
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())
    return True
