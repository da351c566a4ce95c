"""What every stage shares: error handling, exit codes, the `--json` last line, progress."""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NoReturn, TypeVar

import typer

F = TypeVar("F", bound=Callable[..., Any])

JSON_OPTION = typer.Option(False, "--json", help="print one JSON object as the last stdout line")
OUT_OPTION = typer.Option(..., "-o", "--output", help="artifact to write (HDF5)")


def emit_json(obj: dict) -> None:
    print(json.dumps(obj, default=_json_default))


def _json_default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")


def handle_errors(fn: F) -> F:
    """Turn RotorError into a one-line message and its exit code (2 input, 1 check failed).

    A CheckFailed that reaches here stopped the computation before it had a result (a
    stage checks before it writes): the message adds that nothing was written and the
    stage's ``output`` was left as it was."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from ..errors import CheckFailed, RotorError

        try:
            return fn(*args, **kwargs)
        except RotorError as exc:
            msg = str(exc)
            if isinstance(exc, CheckFailed) and kwargs.get("output") is not None:
                msg = failed_message(msg, Path(kwargs["output"]))
            typer.echo(f"error: {msg}", err=True)
            if kwargs.get("json_out"):
                emit_json({"error": msg, "exit_code": exc.exit_code})
            raise typer.Exit(exc.exit_code) from None

    return wrapper  # type: ignore[return-value]


def failed_message(failure: str, output: Path, written: Sequence[Path] = ()) -> str:
    """``failure`` and where the result went: the .failed files ``written`` instead of
    ``output`` (rotorcli.artifacts.checked_path) or, with none, that there was no result;
    either way ``output`` itself was not touched."""
    kept = f"{output} left unchanged" if output.exists() else f"nothing written to {output}"
    failure = failure.rstrip(". ")
    if written:
        return (f"{failure}; the result was written to {', '.join(map(str, written))} "
                f"instead, {kept}")
    return f"{failure}; no result to write, {kept}"


def exit_failed_check(failure: str, output: Path, written: Sequence[Path],
                      summary: dict | None = None, json_out: bool = False) -> NoReturn:
    """End a stage whose result failed its check and was written to the .failed paths
    ``written``: the error (where the result went) on stderr, ``summary`` with ``error``
    and ``exit_code`` as the one --json line, exit code 1."""
    from ..errors import CheckFailed

    msg = failed_message(failure, output, written)
    if json_out:
        emit_json({**(summary or {}), "error": msg, "exit_code": CheckFailed.exit_code})
    typer.echo(f"error: {msg}", err=True)
    raise typer.Exit(CheckFailed.exit_code)


@contextmanager
def progress_bar(description: str) -> Iterator[Callable[[str, int, int], None]]:
    """A rich progress display on stderr; yields a callback (stage, done, total)."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(stderr=True)
    with Progress(TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn(),
                  console=console, transient=True, disable=not sys.stderr.isatty()) as prog:
        tasks: dict[str, Any] = {}

        def update(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = prog.add_task(f"{description}: {stage}", total=total)
            prog.update(tasks[stage], completed=done, total=total)

        yield update
