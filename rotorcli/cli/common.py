"""What every stage shares: error handling, exit codes, the `--json` last line, progress."""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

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
    """Turn RotorError into a one-line message and its exit code (2 input, 1 check failed)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from ..errors import RotorError

        try:
            return fn(*args, **kwargs)
        except RotorError as exc:
            typer.echo(f"error: {exc}", err=True)
            if kwargs.get("json_out"):
                emit_json({"error": str(exc), "exit_code": exc.exit_code})
            raise typer.Exit(exc.exit_code) from None

    return wrapper  # type: ignore[return-value]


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
