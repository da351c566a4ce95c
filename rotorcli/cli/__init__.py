"""The `rotor` command: one small module per stage, each a thin layer over the library.

Heavy imports happen inside the commands so that `rotor --help` stays instant.
"""

from __future__ import annotations

import sys
from typing import NoReturn

import typer
from typer.core import TyperGroup

#: `rotor --help` lists the commands in the order a pipeline runs them; a command not named
#: here (a new stage) comes after the pipeline's, before the tools that read any artifact
PIPELINE_ORDER = (
    "build", "modes", "campbell", "figures", "reduce", "measure", "import-csv", "import",
    "check-record", "identify", "bias-study", "diagnose", "balance", "synth", "robust", "sweep",
    "export", "rundown", "compare", "metrics", "diff", "report",
)
TOOLS_LAST = ("inspect", "info")


class PipelineOrder(TyperGroup):
    """Typer's group with the commands listed in :data:`PIPELINE_ORDER`."""

    def list_commands(self, ctx) -> list[str]:
        names = list(self.commands)

        def key(name: str) -> tuple[int, int]:
            if name in PIPELINE_ORDER:
                return (0, PIPELINE_ORDER.index(name))
            if name in TOOLS_LAST:
                return (2, TOOLS_LAST.index(name))
            return (1, names.index(name))

        return sorted(names, key=key)


app = typer.Typer(
    name="rotor",
    cls=PipelineOrder,
    help="Flexible rotors coupled through magnetic bearings to flexible secondary shafts: "
    "build -> reduce -> measure -> identify -> diagnose -> balance -> synth -> rundown -> report.",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    # help text is plain text: "[external_x1..]" and "[speed]" must not be read as rich markup
    rich_markup_mode=None,
)


def _version(value: bool) -> None:
    if value:
        from .. import __version__

        typer.echo(f"rotor {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    ctx: typer.Context,
    threads: str = typer.Option(
        None, "--threads", envvar="ROTOR_THREADS", metavar="N",
        help="BLAS threads for this stage (default: the stage's policy, 1 for every stage; "
        "0 or 'default': the libraries' own). Also from $ROTOR_THREADS."),
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                 help="print the version and exit"),
) -> None:
    """Set the thread policy before the stage loads numpy (see rotorcli/threads.py)."""
    from ..errors import InputError
    from ..threads import apply, parse_threads, threads_for

    try:
        n = parse_threads(threads, "--threads / ROTOR_THREADS")
    except InputError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    apply(threads_for(ctx.invoked_subcommand, n))


from . import balance as _balance  # noqa: E402,F401
from . import build as _build  # noqa: E402,F401  (registers commands)
from . import compare as _compare  # noqa: E402,F401
from . import diagnose as _diagnose  # noqa: E402,F401
from . import export as _export  # noqa: E402,F401
from . import identify as _identify  # noqa: E402,F401
from . import importing as _importing  # noqa: E402,F401
from . import info as _info  # noqa: E402,F401
from . import inspect as _inspect  # noqa: E402,F401
from . import measure as _measure  # noqa: E402,F401
from . import metrics as _metrics  # noqa: E402,F401
from . import reduce as _reduce  # noqa: E402,F401
from . import report as _report  # noqa: E402,F401
from . import robust as _robust  # noqa: E402,F401
from . import rundown as _rundown  # noqa: E402,F401
from . import synth as _synth  # noqa: E402,F401


def run(argv: list[str] | None = None) -> int:
    """Run the `rotor` app on ``argv`` (default: ``sys.argv[1:]``) and return its exit code
    (0 success, 1 a failed check, 2 bad input, 128 + N a signal), as the app's own
    ``SystemExit`` gives it (a message instead of a code is printed and gives 1).

    SciPy's import-time docstring notes and its import of numpy's unused submodules are
    skipped first (:mod:`rotorcli.cli.startup`)."""
    from .startup import light_scipy_import

    light_scipy_import()
    try:
        app(args=argv)
    except SystemExit as exc:
        return _exit_code(exc.code)
    return 0


def _exit_code(code: object) -> int:
    """``SystemExit.code`` as the exit status the interpreter would give it."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    print(code, file=sys.stderr)
    return 1


def leave(code: int) -> NoReturn:
    """End the process with ``code`` without the interpreter's teardown, when that is safe.

    After a stage, the teardown frees every module and object one by one (numpy, scipy,
    h5py, the stage's arrays): 0.1-0.2 s of the `rotor synth hinf` command's 1.5 s on the
    thesis rig, with nothing left to do. Here the exit handlers run first (:mod:`atexit`:
    multiprocessing's children, temporary folders, logging), stdout and stderr are flushed,
    then the process ends (``os._exit``). The normal exit (``sys.exit``) is kept when a
    thread other than the main one is still running (its work is waited for) or an HDF5
    file is still open (the HDF5 library flushes it in its own exit handler, which
    ``os._exit`` would skip), and when flushing stdout fails (a closed pipe: the
    interpreter's own message and status)."""
    import atexit
    import os
    import threading

    alive = [t for t in threading.enumerate()
             if t is not threading.main_thread() and t.is_alive() and not t.daemon]
    if alive or _open_hdf5_files():
        sys.exit(code)
    atexit._run_exitfuncs()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (OSError, ValueError):
        sys.exit(code)
    os._exit(code)


def _open_hdf5_files() -> int:
    """The number of HDF5 files this process still has open (0 if h5py is not loaded)."""
    h5py = sys.modules.get("h5py")
    if h5py is None:
        return 0
    return int(h5py.h5f.get_obj_count(h5py.h5f.OBJ_ALL, h5py.h5f.OBJ_FILE))


def main() -> NoReturn:
    """The `rotor` console script: :func:`run`, then :func:`leave` with its exit code."""
    leave(run())
