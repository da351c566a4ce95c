"""Progress of a long stage, on stderr: a rich bar in a terminal, a status line elsewhere.

A stage reports through one callback ``update(stage, done, total, **info)``: ``stage`` names
the step (e.g. "spin-up"), ``done`` of ``total`` units are finished, and ``info`` carries
what the user wants to see beside it (``cost=1.2e-3``, ``speed_hz=48.5``; rendered as
"cost 0.0012", "speed 48.5 Hz"). The same callback drives both displays:

- stderr a terminal: one rich bar per stage, elapsed time, the info fields, filled to its
  total when the stage ends (a new stage, or the end of the run, completes the previous
  one: no bar is left part filled);
- otherwise (CI, a log file, a pipe): a line ``<description>: <stage> <done>/<total>
  (<pct>%) <info> [<elapsed> s]`` at most every ``interval_s`` seconds
  (:data:`STATUS_INTERVAL_S`), the first once the stage has run that long, and a last
  "done" line if any was printed: a stage of a second or two prints nothing, one of a
  minute a dozen lines.

``ROTOR_PROGRESS`` = ``bar`` | ``lines`` | ``off`` overrides the choice.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TextIO

STATUS_INTERVAL_S = 5.0
#: info keys with a unit suffix -> (label, unit)
_UNITS = {"speed_hz": ("speed", "Hz"), "cost": ("cost", ""), "nfev": ("evaluations", ""),
          "gamma": ("gamma", ""), "time_s": ("t", "s")}

Update = Callable[..., None]


def format_info(info: dict[str, Any]) -> str:
    """"speed 48.5 Hz, cost 0.0012" of ``{"speed_hz": 48.5, "cost": 1.2e-3}``."""
    parts = []
    for k, v in info.items():
        label, unit = _UNITS.get(k, (k.replace("_", " "), ""))
        val = f"{v:.4g}" if isinstance(v, float) else str(v)
        parts.append(f"{label} {val}" + (f" {unit}" if unit else ""))
    return ", ".join(parts)


class StatusLines:
    """The non-terminal display: a line at most every ``interval_s`` (module docstring)."""

    def __init__(self, description: str, stream: TextIO, interval_s: float = STATUS_INTERVAL_S,
                 clock: Callable[[], float] = time.monotonic):
        self.description, self.stream, self.interval = description, stream, interval_s
        self.clock = clock
        self.t0 = self.last_line = clock()
        self.printed = 0

    def _write(self, text: str) -> None:
        self.stream.write(f"{self.description}: {text} [{self.clock() - self.t0:.0f} s]\n")
        self.stream.flush()
        self.last_line = self.clock()
        self.printed += 1

    def update(self, stage: str, done: int, total: int, **info: Any) -> None:
        if self.clock() - self.last_line < self.interval:
            return
        pct = f" ({100.0 * done / total:.0f}%)" if total else ""
        extra = format_info(info)
        self._write(f"{stage} {done}/{total}{pct}" + (f", {extra}" if extra else ""))

    def finish(self) -> None:
        """The "done" line, if the run printed any."""
        if self.printed:
            self._write("done")


def mode(stream: TextIO) -> str:
    """"bar", "lines" or "off": ``ROTOR_PROGRESS`` if set, else bar on a terminal."""
    env = os.environ.get("ROTOR_PROGRESS", "").strip().lower()
    if env in ("bar", "lines", "off"):
        return env
    try:
        return "bar" if stream.isatty() else "lines"
    except (AttributeError, ValueError):
        return "lines"


@contextmanager
def progress(description: str, stream: TextIO | None = None,
             interval_s: float = STATUS_INTERVAL_S) -> Iterator[Update]:
    """Yield the ``update(stage, done, total, **info)`` callback of the module docstring."""
    stream = stream if stream is not None else sys.stderr
    how = mode(stream)
    if how == "off":
        yield lambda *a, **k: None
        return
    if how == "lines":
        lines = StatusLines(description, stream, interval_s)
        try:
            yield lines.update
        finally:
            lines.finish()
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(file=stream)
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), TextColumn("{task.fields[info]}"), console=console,
                  transient=True) as prog:
        tasks: dict[str, Any] = {}
        current: list[str] = []

        def update(stage: str, done: int, total: int, **info: Any) -> None:
            if stage not in tasks:
                if current:  # the previous stage is over: fill its bar
                    t = tasks[current[-1]]
                    prog.update(t, completed=prog.tasks[t].total)
                tasks[stage] = prog.add_task(f"{description}: {stage}", total=total, info="")
                current.append(stage)
            prog.update(tasks[stage], completed=done, total=total, info=format_info(info))

        yield update
        for t in tasks.values():
            prog.update(t, completed=prog.tasks[t].total)
