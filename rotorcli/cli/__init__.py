"""The `rotor` command: one small module per stage, each a thin layer over the library.

Heavy imports happen inside the commands so that `rotor --help` stays instant.
"""

from __future__ import annotations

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


def main() -> None:
    app()
