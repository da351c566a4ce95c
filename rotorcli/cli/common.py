"""What every stage shares: error handling, exit codes, the `--json` last line, progress,
the output paths checked before computing, SIGINT/SIGTERM."""

from __future__ import annotations

import functools
import json
import math
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NoReturn, TypeVar

import typer

F = TypeVar("F", bound=Callable[..., Any])



def output_path(value: str) -> Path:
    """Parser of the -o options: the path as given, refusing one that names a folder (a
    trailing '/', which Path would drop: `-o newdir/` must not write a file `newdir`)."""
    if value == "" or value.endswith(("/", os.sep)) or os.path.basename(value) in (".", ".."):
        raise typer.BadParameter(f"{value!r} names a folder (or is empty); give a file path, "
                                 "e.g. a file inside it")
    return Path(value)


def quantity(dimension: str) -> Callable[[Any], float]:
    """Parser of an option with a physical unit: a bare number is SI, or the number with a
    unit the rig YAML accepts for that dimension (rotorcli/units.py), e.g. ``--speed "3000
    rpm"``, ``--kp "10 N/mm"``. A bad value is a usage error (exit 2) naming the allowed
    units."""

    def parse(value: Any) -> float:
        from ..units import SI_UNIT, parse_option

        try:
            if isinstance(value, str) and value.split() and not math.isfinite(
                    float(value.split()[0])):
                raise ValueError("not a finite number; give a finite value")
        except ValueError as exc:
            if "finite" in str(exc):
                raise typer.BadParameter(f"{value!r}: {exc}") from None
        try:
            return parse_option(value, dimension)
        except ValueError as exc:
            unit = SI_UNIT[dimension] or "a plain number"
            raise typer.BadParameter(f"{value!r}: {exc} (a bare number is in {unit})") from None

    parse.__name__ = f"{dimension}_quantity"
    return parse


JSON_OPTION = typer.Option(False, "--json", help="print one JSON object as the last stdout line")
OUT_OPTION = typer.Option(..., "-o", "--output", help="artifact to write (HDF5)",
                          parser=output_path)


def emit_json(obj: dict) -> None:
    print(json.dumps(obj, default=_json_default))


def _json_default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")


def check_output(output: str | Path, inputs: Sequence[str | Path | None] = (), *,
                 option: str = "-o/--output", siblings: Sequence[str | Path] = (),
                 failed: bool = False) -> Path:
    """Refuse, before the stage computes, an output it could not write or should not
    (rotorcli.artifacts.output_problem: a folder, one of the stage's ``inputs``, a folder
    that is a file or read-only, a name too long...): OutputError, exit 2, naming ``option``
    and the path. ``siblings``: the other files the stage writes beside it (figures, the
    reduced model); ``failed``: the stage may write the .failed names instead (checked too).
    Returns ``output`` as a Path. The HDF5 ``inputs`` are then probed for corruption ahead,
    in forked children (rotorcli.artifacts.probe_ahead): a stage that checks its output
    before it loads its own modules has those walks done while it imports."""
    from ..artifacts import failed_path, output_problem, probe_ahead
    from ..errors import OutputError

    paths = [Path(output), *(Path(s) for s in siblings)]
    if failed:
        paths += [failed_path(p) for p in paths]
    ins = [Path(i) for i in inputs if i is not None]
    for p in paths:
        why = output_problem(p, ins)
        if why:
            raise OutputError(f"{p}: {why}", field=option)
    probe_ahead(ins)
    return Path(output)


def check_folder(folder: str | Path, inputs: Sequence[str | Path | None] = (), *,
                 option: str = "-d/--outdir") -> Path:
    """:func:`check_output` for an option naming a folder to write files into: it exists as
    a folder or can be created, and files can be created in it."""
    from ..artifacts import output_problem
    from ..errors import OutputError

    d = Path(folder)
    if d.exists() and not d.is_dir():
        raise OutputError(f"{d}: is a file, not a folder", field=option)
    why = output_problem(d / "figure.png", [Path(i) for i in inputs if i is not None])
    if why:
        raise OutputError(f"{d}: {why}", field=option)
    return d


def _quiet_lost_interrupt(hook: Callable[[Any], object]) -> Callable[[Any], object]:
    """An unraisable hook that drops an :class:`~rotorcli.artifacts.Interrupted` which
    Python could not propagate (the signal arrived inside a weakref callback or a
    ``__del__``) instead of printing its traceback: the signal is recorded
    (``received_interrupt``) and the stage stops on it; anything else goes to ``hook``."""
    from ..artifacts import Interrupted

    def quiet(unraisable: Any) -> object:
        if isinstance(unraisable.exc_value, Interrupted):
            return None
        return hook(unraisable)

    return quiet


def _install_interrupts() -> Callable[[], None]:
    """SIGINT and SIGTERM raise rotorcli.artifacts.Interrupted while the stage runs (so its
    atomic writes clean up); returns the function that puts the previous handlers back. A
    signal that is ignored (nohup, a background job) stays ignored. Main thread only."""
    from ..artifacts import interrupt_handler, reset_interrupts

    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    reset_interrupts()
    previous = {}
    for s in (signal.SIGINT, signal.SIGTERM):
        old = signal.getsignal(s)
        if old is not signal.SIG_IGN:
            previous[s] = old
            signal.signal(s, interrupt_handler)
    hook = sys.unraisablehook
    sys.unraisablehook = _quiet_lost_interrupt(hook)

    def restore() -> None:
        for s, old in previous.items():
            signal.signal(s, old if old is not None else signal.SIG_DFL)
        sys.unraisablehook = hook
        reset_interrupts()

    return restore


def _fingerprint(path: Path | None) -> tuple | None:
    try:
        st = os.stat(path) if path is not None else None
    except OSError:
        return None
    return None if st is None else (st.st_ino, st.st_mtime_ns, st.st_size)


def handle_errors(fn: F) -> F:
    """Turn RotorError into a one-line message and its exit code (2 input, 1 check failed);
    SIGINT/SIGTERM into "interrupted" and 130/143 (128 + the signal number).

    A CheckFailed that reaches here stopped the computation before it had a result (a
    stage checks before it writes): the message adds that nothing was written and the
    stage's ``output`` was left as it was. An interrupt unwinds the stage (its atomic
    writes remove their temporaries) and says whether ``output`` was left as it was."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from ..artifacts import Interrupted, received_interrupt
        from ..errors import CheckFailed, RotorError

        out = kwargs.get("output")
        out = Path(out) if out is not None else None
        before = _fingerprint(out)
        restore = _install_interrupts()
        try:
            result = fn(*args, **kwargs)
            if received_interrupt() is not None:  # its Interrupted was lost in a callback
                raise Interrupted(received_interrupt())
            return result
        except KeyboardInterrupt as exc:  # rotorcli.artifacts.Interrupted, or a bare Ctrl-C
            code = int(getattr(exc, "exit_code", 128 + signal.SIGINT))
            name = signal.Signals(code - 128).name if code > 128 else "SIGINT"
            msg = f"interrupted ({name})"
            if out is not None:
                now = _fingerprint(out)
                msg += (f"; {out} left unchanged" if now is not None and now == before else
                        f"; nothing written to {out}" if now is None else
                        f"; {out} was written before the interrupt")
            typer.echo(f"error: {msg}", err=True)
            if kwargs.get("json_out"):
                emit_json({"error": msg, "exit_code": code})
            raise typer.Exit(code) from None
        except RotorError as exc:
            msg = str(exc)
            if isinstance(exc, CheckFailed) and kwargs.get("output") is not None:
                msg = failed_message(msg, Path(kwargs["output"]))
            typer.echo(f"error: {msg}", err=True)
            if kwargs.get("json_out"):
                emit_json({"error": msg, "exit_code": exc.exit_code})
            raise typer.Exit(exc.exit_code) from None
        finally:
            restore()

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
def progress_bar(description: str) -> Iterator[Callable[..., None]]:
    """Progress on stderr (rotorcli/progress.py: a rich bar in a terminal, a status line every
    few seconds otherwise); yields a callback ``(stage, done, total, **info)``."""
    from ..progress import progress

    with progress(description) as update:
        yield update
