"""The `rotor` command: one small module per stage, each a thin layer over the library.

Heavy imports happen inside the commands so that `rotor --help` stays instant.
"""

from __future__ import annotations

import typer

app = typer.Typer(
    name="rotor",
    help="Flexible rotors coupled through magnetic bearings to flexible secondary shafts: "
    "build -> reduce -> measure -> identify -> diagnose -> balance -> synth -> rundown -> report.",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)



@app.callback()
def _root(
    ctx: typer.Context,
    threads: str = typer.Option(
        None, "--threads", envvar="ROTOR_THREADS", metavar="N",
        help="BLAS threads for this stage (default: the stage's policy, 1 for every stage; "
        "0 or 'default': the libraries' own). Also from $ROTOR_THREADS."),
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
from . import identify as _identify  # noqa: E402,F401
from . import info as _info  # noqa: E402,F401
from . import inspect as _inspect  # noqa: E402,F401
from . import measure as _measure  # noqa: E402,F401
from . import metrics as _metrics  # noqa: E402,F401
from . import reduce as _reduce  # noqa: E402,F401
from . import report as _report  # noqa: E402,F401
from . import rundown as _rundown  # noqa: E402,F401
from . import synth as _synth  # noqa: E402,F401


def main() -> None:
    app()
