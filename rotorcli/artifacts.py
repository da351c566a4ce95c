"""HDF5 artifacts: atomic writes, provenance, validated reading.

Every artifact is one HDF5 file whose root attributes say what it is (``format``,
``format_version``) and how it was made (tool version, git commit, command line, UTC time,
SHA-256 of the config text and of every input artifact). Datasets carry a ``units`` attribute.

Every file the tool writes (artifacts, PNGs, JSON, HTML) goes through :func:`atomic_path`: a
temporary name beside the target, renamed only when complete and given the mode a new file
gets (0o666 & ~umask: 0644 under umask 022), so a crash never leaves a half-written file nor
replaces a good one. A result that failed its check goes to :func:`failed_path`
(``good.h5`` -> ``good.failed.h5``), never over the good one (:func:`checked_path`), with a
root attribute ``check_failed`` saying why (:func:`checked_provenance`).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import functools
import hashlib
import json
import os
import re
import shlex
import signal
import stat
import subprocess
import sys
import tempfile
import uuid
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from . import __version__
from .errors import InputError

PROVENANCE_KEYS = ("tool_version", "git_commit", "command", "created_utc", "config_sha256",
                   "inputs")


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def git_commit() -> str | None:
    """The commit of the source tree this package runs from, '+dirty' if modified; else None."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                             text=True, timeout=5)
        if rev.returncode != 0:
            return None
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                cwd=here, capture_output=True, text=True, timeout=5)
        dirty = "+dirty" if status.returncode == 0 and status.stdout.strip() else ""
        return rev.stdout.strip() + dirty
    except (OSError, subprocess.SubprocessError):
        return None


def provenance(config_text: str | None = None, inputs: list[str | Path] = ()) -> dict[str, Any]:
    """Provenance record of the running command."""
    in_list = []
    for p in inputs:
        fmt = None
        with contextlib.suppress(OSError, ValueError):
            with h5py.File(p, "r") as f:
                fmt = str(f.attrs.get("format", ""))
        in_list.append({"path": str(p), "sha256": sha256_file(p), "format": fmt})
    return {
        "tool_version": __version__,
        "git_commit": git_commit() or "unknown",
        "command": shlex.join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "created_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "config_sha256": sha256_bytes(config_text.encode()) if config_text is not None else "",
        "inputs": json.dumps(in_list),
    }


def new_file_mode() -> int:
    """The permission bits ``open()`` gives a new file: 0o666 & ~umask (0o644 under 022)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


# ---------------------------------------------------------------------------------------
# Writing. A temporary is named ``.NAME.<pid>.<8 random>.tmp`` beside its target: hidden
# (no glob for *.h5 or *.png takes it for an output), and carrying the writer's process id
# so that the next writer of the same target removes what a killed run left behind
# (:func:`remove_stale_temporaries`) without ever touching a running writer's temporary.
# SIGINT and SIGTERM raise :class:`Interrupted` (the CLI installs :func:`interrupt_handler`),
# so the writers' cleanup runs; SIGKILL is seen by no one: its temporaries are the stale ones.

#: the longest file name assumed when naming temporaries (NAME_MAX of Linux file systems)
NAME_MAX = 255
#: what a temporary adds to ".NAME.": the pid (<= 7 digits), "." 8 random ".tmp"
_TMP_EXTRA = 21
_TMP_TAIL = re.compile(r"(\d+)\.[a-z0-9_]{8}\.tmp")
#: temporaries this process created and has not yet renamed or removed
_LIVE: set[str] = set()


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived: raised by :func:`interrupt_handler` so that every ``with``
    block unwinds (the atomic writers remove their temporaries, the previous outputs stay).
    The CLI exits with :attr:`exit_code` = 128 + the signal number (130, 143)."""

    def __init__(self, signum: int):
        self.signum = int(signum)
        self.exit_code = 128 + self.signum
        super().__init__(signal.Signals(self.signum).name)


_defer_depth = 0
_pending: list[int] = []
#: signals :func:`interrupt_handler` raised for: kept, because Python drops an exception
#: raised where it cannot propagate (a weakref callback, __del__) and the stage would go on
_received: list[int] = []


def interrupt_handler(signum: int, frame: object) -> None:
    """Signal handler (SIGINT, SIGTERM): raise :class:`Interrupted`, or, inside
    :func:`deferred_interrupts`, when that block ends. A second signal while the first
    unwinds gets the default action (a second Ctrl-C kills at once). The signal is also
    recorded (:func:`received_interrupt`): an atomic write does not rename its outputs
    into place after one, even if the exception was lost."""
    if _defer_depth:
        _pending.append(signum)
        return
    _received.append(signum)
    for s in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(ValueError, OSError):
            if signal.getsignal(s) is interrupt_handler:
                signal.signal(s, signal.SIG_DFL)
    raise Interrupted(signum)


def received_interrupt() -> int | None:
    """The first signal :func:`interrupt_handler` raised for since
    :func:`reset_interrupts`, or None."""
    return _received[0] if _received else None


def reset_interrupts() -> None:
    """Forget the signals received (a new stage starts)."""
    _received.clear()
    _pending.clear()


@contextlib.contextmanager
def deferred_interrupts() -> Iterator[None]:
    """A block that :func:`interrupt_handler` does not break into: a signal arriving
    inside is raised as :class:`Interrupted` when the block ends (renaming a set of outputs
    into place, removing temporaries)."""
    global _defer_depth
    _defer_depth += 1
    try:
        yield
    finally:
        _defer_depth -= 1
    if not _defer_depth and _pending:
        signum = _pending[0]
        _pending.clear()
        interrupt_handler(signum, None)


def _tmp_prefix(target: Path) -> str:
    """``.NAME.`` of ``target``'s temporaries; NAME cut so that a temporary's name fits in
    :data:`NAME_MAX` bytes."""
    name = target.name
    while name and len(os.fsencode(name)) > NAME_MAX - 2 - _TMP_EXTRA:
        name = name[:-1]
    return f".{name}."


@functools.lru_cache(maxsize=1)
def _boot_time() -> float | None:
    with contextlib.suppress(OSError, ValueError, StopIteration):
        with open("/proc/stat") as fh:
            return float(next(ln for ln in fh if ln.startswith("btime")).split()[1])
    return None


def _writer_alive(pid: int, mtime: float) -> bool:
    """Whether process ``pid`` may still be writing a temporary last modified at ``mtime``:
    it exists, is not a zombie and (where /proc says) started before that time (else the
    pid was reused by another process). Unknown counts as alive."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # PermissionError: another user's live process
        return True
    try:
        with open(f"/proc/{pid}/stat") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
        if fields[0] in ("Z", "X"):  # exited, not yet reaped by its parent
            return False
        boot = _boot_time()
        if boot is not None:
            return boot + int(fields[19]) / os.sysconf("SC_CLK_TCK") <= mtime + 2.0
    except (OSError, ValueError, IndexError):
        pass
    return True


def remove_stale_temporaries(target: str | Path) -> list[Path]:
    """Remove the temporaries of ``target`` that a killed writer left beside it
    (``.NAME.<pid>.XXXXXXXX.tmp`` whose process ``pid`` no longer runs; SIGKILL, a crash, a
    power cut). A running writer's temporary (this process's, a concurrent stage's) is kept.
    Every atomic write calls this for its targets; returns the paths removed."""
    target = Path(target)
    prefix = _tmp_prefix(target)
    removed: list[Path] = []
    try:
        entries = [e for e in os.scandir(target.parent) if e.name.startswith(prefix)]
    except OSError:
        return removed
    for e in entries:
        m = _TMP_TAIL.fullmatch(e.name[len(prefix):])
        if not m:
            continue
        try:
            st = e.stat(follow_symlinks=False)
        except OSError:
            continue
        if stat.S_ISREG(st.st_mode) and not _writer_alive(int(m[1]), st.st_mtime):
            with contextlib.suppress(OSError):
                os.unlink(e.path)
                removed.append(Path(e.path))
    return removed


def _new_temporary(target: Path) -> Path:
    """A new empty temporary beside ``target`` (stale ones removed first)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(target)
    fd, tmp = tempfile.mkstemp(prefix=f"{_tmp_prefix(target)}{os.getpid()}.", suffix=".tmp",
                               dir=target.parent)
    os.close(fd)
    _LIVE.add(tmp)
    return Path(tmp)


def _sync(path: Path) -> None:
    """Flush ``path`` to the disk (so a rename never publishes a file whose data is not
    there, and a late write error, e.g. on a network file system, is seen here)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_error(exc: OSError, targets: Sequence[Path], replaced: Sequence[Path]) -> Exception:
    """The exit-2 error of a write that failed (disk full, I/O error, folder removed)."""
    from .errors import OutputError

    why = exc.strerror or str(exc)
    names = ", ".join(map(str, targets))
    if replaced:
        state = "only " + ", ".join(map(str, replaced)) + " replaced"
    elif len(targets) == 1:
        t = targets[0]
        state = f"{t} left unchanged" if t.exists() else f"nothing written to {t}"
    else:
        state = "none of them replaced"
    return OutputError(f"cannot write {names}: {why}; {state}")


@contextlib.contextmanager
def atomic_paths(targets: Sequence[str | Path]) -> Iterator[list[Path]]:
    """The outputs of one stage, replaced as a set: yields one temporary per target (see
    :func:`atomic_path`); when the block completes, each is flushed, given
    :func:`new_file_mode` and renamed over its target, the first target last (the one a
    Makefile names: if the set is cut short, it is still the old one, so make runs the
    stage again). SIGINT/SIGTERM wait until the renames are done. If the block raises, every
    temporary is removed and no target is touched. An OSError (disk full, I/O error) becomes
    an OutputError (exit 2) saying what was left as it was. A stage whose outputs are read
    together also records one run id in each (:func:`new_run_id`, :func:`check_run_set`).

    A target that is itself a temporary of this process (a writer called with the path an
    enclosing atomic write yielded) is yielded as it is: the enclosing block renames it."""
    targets = [Path(t) for t in targets]
    own = [str(t) in _LIVE for t in targets]
    if all(own):
        yield list(targets)
        return
    tmps: list[Path] = []
    replaced: list[Path] = []
    try:
        with deferred_interrupts():
            for t, mine in zip(targets, own, strict=True):
                tmps.append(t if mine else _new_temporary(t))
        yield list(tmps)
        with deferred_interrupts():
            if _received:  # an Interrupted lost in a callback: do not publish
                raise Interrupted(_received[0])
            todo = [(tmp, t) for tmp, t, mine in zip(tmps, targets, own, strict=True)
                    if not mine]
            mode = new_file_mode()
            for tmp, _ in todo:
                _sync(tmp)
                os.chmod(tmp, mode)
            for tmp, t in reversed(todo):
                os.replace(tmp, t)
                _LIVE.discard(str(tmp))
                replaced.append(t)
                _written_here(t)
    except BaseException as exc:
        with deferred_interrupts():
            for tmp, mine in zip(tmps, own, strict=False):
                if not mine and str(tmp) in _LIVE:
                    with contextlib.suppress(OSError):
                        os.unlink(tmp)
                    _LIVE.discard(str(tmp))
        if isinstance(exc, OSError) and exc.errno is not None:
            raise _write_error(exc, [t for t, mine in zip(targets, own, strict=True)
                                     if not mine], replaced) from None
        raise


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``target`` (same folder, hidden name
    ``.NAME.<pid>.XXXXXXXX.tmp``) that becomes ``target`` when the block completes: the
    file is flushed, gets :func:`new_file_mode` and is renamed over ``target``. If the block
    raises (an error, SIGINT/SIGTERM), the temporary file is removed and ``target`` is left
    as it was; temporaries of killed writers of ``target`` are removed first
    (:func:`remove_stale_temporaries`). Writers name the file format explicitly (the
    temporary name has no telling suffix). See :func:`atomic_paths` for the details."""
    with atomic_paths([target]) as (tmp,):
        yield tmp


#: the longest path the kernel takes (PATH_MAX of Linux)
PATH_MAX = 4096


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)


def output_problem(target: str | Path, inputs: Sequence[str | Path] = ()) -> str | None:
    """Why an atomic write of ``target`` would fail or do harm, or None: checked by every
    stage before it computes (cli.common.check_output). Refused: an empty path or one that
    names a folder (a trailing '/'), a name longer than :data:`NAME_MAX` bytes (or a path
    longer than :data:`PATH_MAX`), an existing folder or non-regular file (device, pipe),
    one of ``inputs``, a folder that is a file or cannot be created, and a folder in which no
    file can be created (read-only, no permission: tried with a temporary, as the write will)."""
    raw = os.fspath(target)
    if raw == "":
        return "the path is empty; give a file path"
    if raw.endswith(os.sep) or os.path.basename(raw) in (".", ".."):
        return "names a folder (ends with '/'); give a file path, e.g. a file inside it"
    t = Path(raw)
    n = len(os.fsencode(t.name))
    if n > NAME_MAX:
        return (f"the file name is {n} bytes long; file names are limited to {NAME_MAX} "
                "bytes")
    if len(os.fsencode(os.path.abspath(raw))) >= PATH_MAX:
        return f"the path is longer than {PATH_MAX} bytes"
    try:
        st: os.stat_result | None = os.stat(t)
    except (FileNotFoundError, NotADirectoryError):
        st = None
    except OSError as exc:
        return f"cannot be examined ({exc.strerror})"
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            return "is an existing folder; give a file path (a file inside it)"
        if not stat.S_ISREG(st.st_mode):
            return "exists and is not a regular file (a device, pipe or socket)"
    for i in inputs:
        if _same_file(t, Path(i)):
            return (f"is also an input of this command ({i}): writing the result there "
                    "would replace the input")
    folder, missing = t.parent, []
    while True:
        try:
            fst = os.stat(folder)
            break
        except (FileNotFoundError, NotADirectoryError):
            if folder == folder.parent:
                return f"no folder of {t} exists"
            missing.append(folder.name)
            folder = folder.parent
        except OSError as exc:
            return f"the folder {folder} cannot be examined ({exc.strerror})"
    if not stat.S_ISDIR(fst.st_mode):
        if not missing:
            return f"its folder {folder} is a file, not a folder"
        return f"the folder {t.parent} cannot be created: {folder} is a file, not a folder"
    for name in missing:
        if len(os.fsencode(name)) > NAME_MAX:
            return (f"the folder name {name[:24]!r}... is {len(os.fsencode(name))} bytes long; "
                    f"names are limited to {NAME_MAX} bytes")
    if missing:
        if not os.access(folder, os.W_OK | os.X_OK):
            return f"the folder {t.parent} cannot be created: {folder} is not writable"
        return None
    try:
        with deferred_interrupts():
            probe = _new_temporary(t)
            os.unlink(probe)
            _LIVE.discard(str(probe))
    except OSError as exc:
        return f"no file can be created in the folder {folder} ({exc.strerror})"
    return None


def new_run_id() -> str:
    """A fresh id for the outputs of one run (root attribute ``run_id`` of each)."""
    return uuid.uuid4().hex


def run_set_attrs(run_id: str, paths: Sequence[str | Path]) -> dict[str, str]:
    """Root attributes of one HDF5 output of a set written together: ``run_id`` and
    ``run_set`` (the file names of the set's HDF5 outputs, JSON), so that a reader can tell
    a pair that was not written by the same run (:func:`check_run_set`)."""
    return {"run_id": run_id, "run_set": json.dumps([Path(p).name for p in paths])}


def check_run_set(path: str | Path) -> None:
    """Refuse (InputError, exit 2, naming both files) an artifact whose set siblings
    (root attribute ``run_set``, beside it) were written by another run: a different
    ``run_id``, e.g. a new identified.h5 beside an old identified.reduced.h5 because a run
    was killed between the two renames or one file was copied over. A sibling that is
    absent is not checked."""
    p = Path(path)

    def ids(q: Path) -> tuple[str | None, list[str]]:
        with h5py.File(q, "r") as f:
            rid, names = f.attrs.get("run_id"), f.attrs.get("run_set")
        rid = rid.decode() if isinstance(rid, bytes) else rid
        names = names.decode() if isinstance(names, bytes) else names
        try:
            sib = json.loads(names) if names else []
        except ValueError:
            sib = []
        if not isinstance(sib, list):
            sib = []
        sib = [n for n in sib if isinstance(n, str) and "/" not in n and n not in ("", ".", "..")]
        return (None if rid is None else str(rid)), sib

    try:
        rid, siblings = ids(p)
    except Exception:  # not readable as HDF5: the reader's own checks say so
        return
    for name in siblings:
        q = p.with_name(name)
        if q.name == p.name or not q.exists():
            continue
        try:
            other, _ = ids(q)
        except Exception:  # unreadable: not the same run's file either
            other = None
        if other != rid:
            raise InputError(
                f"{p} (run_id {rid}) and {q} (run_id {other}) were not written by the same "
                f"run: one was replaced without the other (a run killed between the two, or "
                f"a file copied over); run the stage that writes them again", file=None)


def failed_path(path: str | Path) -> Path:
    """Where a result that failed its check is written: ``<stem>.failed<suffix>`` beside
    ``path`` (``good.h5`` -> ``good.failed.h5``, ``fit.png`` -> ``fit.failed.png``)."""
    p = Path(path)
    return p.with_name(f"{p.stem}.failed{p.suffix}")


def is_failed(path: str | Path) -> bool:
    """True for a failed run's output written by :func:`failed_path` (``x.failed.h5``)."""
    return Path(path).stem.endswith(".failed")


def checked_path(path: str | Path, passed: bool) -> Path:
    """The path to write a stage's result to: ``path`` if the result passed its check,
    else :func:`failed_path` (so a failed run never replaces a good ``path``)."""
    return Path(path) if passed else failed_path(path)


def checked_provenance(prov: dict[str, Any], failure: str) -> dict[str, Any]:
    """``prov`` plus, for a result that failed its check, the root attribute
    ``check_failed`` saying why (``rotor inspect`` shows it)."""
    return {**prov, "check_failed": failure} if failure else prov


@contextlib.contextmanager
def h5_image(path: str | Path, mode: str = "w") -> Iterator[h5py.File]:
    """An HDF5 file built in memory and written to ``path`` in one piece when the block
    completes (``mode`` 'w': a new file; 'a': starting from the file at ``path``). Use on a
    temporary from :func:`atomic_path`. HDF5 itself never writes to the disk, so a write that
    fails (disk full, I/O error) is one ordinary OSError (exit 2 through atomic_path) and no
    half-flushed HDF5 file stays open (h5py cannot close one whose flush fails, and then
    crashes the interpreter at exit). If the block raises, ``path`` is not written."""
    if mode not in ("w", "a"):
        raise ValueError(f"h5_image: mode {mode!r}, expected 'w' or 'a'")
    f = h5py.File(str(path), "w" if mode == "w" else "r+", driver="core", backing_store=False)
    try:
        yield f
        f.flush()
        image = f.id.get_file_image()
    finally:
        f.close()
    write_bytes(path, image)


def write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` (truncating it): where every HDF5 artifact reaches the
    disk (:func:`h5_image`)."""
    with open(path, "wb") as fh:
        fh.write(data)


@contextlib.contextmanager
def atomic_h5(path: str | Path, fmt: str, version: int,
              prov: dict[str, Any]) -> Iterator[h5py.File]:
    """Open a temporary HDF5 file (in memory, :func:`h5_image`) that becomes ``path`` only
    if the block completes (:func:`atomic_path`)."""
    with atomic_path(path) as tmp, h5_image(tmp) as f:
        f.attrs["format"] = fmt
        f.attrs["format_version"] = version
        for k, v in prov.items():
            f.attrs[k] = v
        yield f


def write_array(group: h5py.Group, name: str, data: Any, units: str, **attrs: Any) -> h5py.Dataset:
    """Write ``data`` as dataset ``name`` with its ``units`` (use '1' for dimensionless)."""
    arr = np.asarray(data)
    if arr.dtype.kind in "UO":
        arr = np.asarray(arr, dtype=object).astype(str)
        ds = group.create_dataset(name, data=arr.astype(h5py.string_dtype()))
    else:
        ds = group.create_dataset(name, data=arr, compression="gzip" if arr.size > 4096 else None)
    ds.attrs["units"] = units
    for k, v in attrs.items():
        ds.attrs[k] = v
    return ds


def write_text(group: h5py.Group, name: str, text: str) -> None:
    ds = group.create_dataset(name, data=text, dtype=h5py.string_dtype())
    ds.attrs["units"] = "text"


# ---------------------------------------------------------------------------------------
# Reading. Every reader goes through :class:`Artifact` (records through
# rotorcli.records.read_record, which uses it): a file that is missing, a directory, not
# HDF5, truncated or corrupted, of another format or version, or whose datasets and
# attributes are not of the type, shape and range the reader asks for, is refused with ONE
# InputError (exit 2) naming the file, the dataset or attribute, the value and what is
# allowed. The rules are in docs/records.md ("Reading artifacts").

#: what h5py and numpy raise on a malformed or corrupted file while it is read
READ_ERRORS = (OSError, KeyError, ValueError, TypeError, IndexError, RuntimeError)
#: what a reader's own code raises on content of the wrong structure (a JSON attribute that
#: is a list where a mapping is expected, ...): turned into InputError by Artifact.__exit__
CONTENT_ERRORS = (*READ_ERRORS, AttributeError)

#: datasets read as text unless the reader says otherwise (Artifact.array): any other
#: dataset stored as text is refused where numbers are expected
TEXT_NAMES = frozenset({
    "axes", "external_axes", "labels", "nodes", "whirl", "critical_whirl", "plane", "planes",
    "kept_labels", "output_labels", "paths", "bearing", "phase", "node", "channels",
    "config", "params_yaml", "truth_yaml", "summary_json"})
#: datasets that may hold complex numbers unless the reader says otherwise: any other
#: dataset holding complex numbers is refused where real numbers are expected
COMPLEX_NAMES = frozenset({
    "eigenvalues", "kept_eigenvalues", "shapes", "left", "alpha", "asis", "runout",
    "natural_unbalance", "correction_unbalance", "predicted_residual", "phasors"})

_MISSING = object()
_KINDS = {int: "int", float: "float", str: "str", bool: "bool"}


def _printable(s: str) -> str:
    """``s`` with what no terminal can print (lone surrogates: h5py's undecodable names)
    escaped."""
    return s.encode("utf-8", "backslashreplace").decode("utf-8")


def _error(message: str, file: str | None, field: str | None = None) -> InputError:
    """InputError naming ``file``; ``message`` names the dataset or attribute itself
    (``field`` is kept on the exception, not repeated as a prefix)."""
    exc = InputError(_printable(message), file=file)
    exc.field = field
    return exc


def _show(v: Any, limit: int = 60) -> str:
    """A value as a message shows it: repr, arrays as a list, cut at ``limit`` characters."""
    if isinstance(v, np.ndarray):
        s = f"an array of shape {v.shape}" + (f" {v.tolist()!r}" if v.size <= 8 else "")
    else:
        s = repr(v.item() if isinstance(v, np.generic) else v)
    return s if len(s) <= limit else s[:limit - 3] + "..."


def _key(k: str | bytes) -> str:
    """An attribute name as text (h5py gives bytes for a name that is not UTF-8)."""
    return k.decode(errors="replace") if isinstance(k, bytes) else _printable(str(k))


def _decode(v: bytes, file: str, field: str, label: str | None = None) -> str:
    try:
        return v.decode()
    except UnicodeDecodeError:
        raise _error(f"{label or field} holds bytes that are not UTF-8 text ({_show(v)})",
                     file, field) from None


def _plain(v: Any, file: str, field: str, label: str | None = None) -> Any:
    """An attribute value as Python: bytes decoded, numpy scalars unwrapped, 0-d arrays
    unwrapped, other arrays kept."""
    if isinstance(v, np.ndarray) and v.ndim == 0:
        v = v[()]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, bytes):
        v = _decode(v, file, field, label)
    return v


def _range_text(kind: str, low: float | None, high: float | None, low_open: bool,
                choices: Sequence[Any] | None, allow_nan: bool) -> str:
    if choices is not None:
        return "one of " + ", ".join(repr(c) for c in choices)
    what = {"int": "an integer", "float": "a finite number", "str": "text", "bool": "true or "
            "false", "text_list": "a list of text"}[kind]
    if kind in ("int", "float"):
        if low is not None and high is not None and not low_open:
            what += f" {low:g}..{high:g}"
        else:
            if low is not None:
                what += f" {'>' if low_open else '>='} {low:g}"
            if high is not None:
                what += f" <= {high:g}"
        if allow_nan:
            what += " (or NaN)"
    return what


def read_attr(obj: h5py.HLObject, name: str, kind: type | str = float, *, file: str,
              where: str = "", default: Any = _MISSING, low: float | None = None,
              high: float | None = None, low_open: bool = False,
              choices: Sequence[Any] | None = None, allow_nan: bool = False) -> Any:
    """Attribute ``name`` of ``obj`` (a file, group or dataset), checked for its type and
    range; InputError naming ``file``, the attribute, its value and what is allowed.

    ``kind``: int (an integer, not a bool, not 1.5, not '1'), float (a number, finite unless
    ``allow_nan`` lets NaN through; int accepted, bool and text refused), str, bool, or
    'text_list' (a 1-D array of text, or one text: returned as a list of str). ``low`` /
    ``high``: inclusive bounds (``low_open``: > low); ``choices``: the allowed values.
    A missing attribute returns ``default`` if given, else is refused. ``where``: the group
    or dataset path for the message ('' for the root)."""
    kind = _KINDS.get(kind, kind)  # type: ignore[arg-type]
    grp = where.strip("/")
    field = f"/{grp}/@{name}" if grp else name
    label = f"attribute {name!r}" + (f" of /{grp}" if grp else "")
    allowed = _range_text(kind, low, high, low_open, choices, allow_nan)
    try:
        present = name in obj.attrs
        raw = obj.attrs[name] if present else None
    except READ_ERRORS as exc:
        raise _error(f"{label} cannot be read ({exc}): the file is corrupted", file,
                     field) from None
    if not present:
        if default is not _MISSING:
            return default
        raise _error(f"{label} is missing; expected {allowed}", file, field)
    v = _plain(raw, file, field, label)

    def bad(why: str = "") -> InputError:
        return _error(f"{label} is {_show(v)}{why}; expected {allowed}", file, field)

    if kind == "text_list":
        if isinstance(v, str):
            return [v]
        if not (isinstance(v, np.ndarray) and v.ndim == 1 and v.dtype.kind in "OSU"):
            raise bad()
        out = [_decode(x, file, field, label) if isinstance(x, bytes) else x
               for x in v.tolist()]
        if not all(isinstance(x, str) for x in out):
            raise bad()
        return out
    if isinstance(v, np.ndarray):
        raise bad(" (an array where one value is expected)")
    if kind == "str":
        if not isinstance(v, str):
            raise bad()
    elif kind == "bool":
        if not isinstance(v, bool):
            raise bad()
    elif kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise bad()
    elif kind == "float":
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise bad()
        v = float(v)
        if np.isnan(v):
            if allow_nan:
                return v
            raise bad()
        if not np.isfinite(v):
            raise bad()
    else:
        raise ValueError(f"read_attr: unknown kind {kind!r}")
    if choices is not None and v not in choices:
        raise bad()
    if kind in ("int", "float") and (
            (low is not None and (v <= low if low_open else v < low))
            or (high is not None and v > high)):
        raise bad()
    return v


#: the metadata probe (:func:`probe_hdf5`): how long it may take, and how many bytes of
#: dataset values it reads (the small datasets; the rest are read by the readers)
PROBE_TIMEOUT_S = 60.0
PROBE_DATA_BYTES = 32 << 20
#: walks started ahead (:func:`probe_ahead`) at most, pending at once
PROBE_AHEAD_MAX = 4


def _walk(file: str) -> int:
    """Touch every object, attribute and (within :data:`PROBE_DATA_BYTES`) dataset value of
    ``file``; returns how many values (attributes and datasets) it read.

    Through h5py's low-level interface, the HDF5 library calls h5py's high-level reads make
    (the objects by ``H5Ovisit`` and ``H5Oopen``, their attributes by ``H5Aiterate``,
    ``H5Aopen`` and ``H5Aread``, the datasets' types, dataspaces and ``H5Dread``), without
    the Python wrappers around each: 12 against 23 ms on the thesis rig's diagnosed model
    (111 objects, 154 attributes). A Python error on one object (a type h5py cannot
    convert...) is not a crash: that object is passed and the walk goes on, so the rest of
    the file is still touched."""
    from h5py import h5a, h5d, h5o, h5s, h5t

    budget = PROBE_DATA_BYTES
    read = 0

    def value(shape, dtype) -> np.ndarray | None:
        """A zeroed array to read a value (an attribute's or a dataset's) of ``shape`` and
        ``dtype`` into (an array type's element shape appended, as h5py's
        reads do), or None for an empty (null) dataspace."""
        if shape is None:
            return None
        if dtype.subdtype is not None:  # an array type: its elements' shape appended
            base, sub = dtype.subdtype
            shape, dtype = tuple(shape) + tuple(sub), base
        return np.zeros(shape, dtype=dtype)

    with h5py.File(file, "r") as f:
        fid = f.id
        names = [b"/"]
        h5o.visit(fid, names.append)
        for name in names:
            try:
                obj = h5o.open(fid, name)
                attrs: list[bytes] = []
                h5a.iterate(obj, lambda n, *_, into=attrs: into.append(n))
                for a in attrs:
                    aid = h5a.open(obj, a)
                    dtype = aid.dtype
                    htype = h5t.py_create(dtype)
                    arr = value(aid.shape, dtype)
                    if arr is not None:
                        aid.read(arr, mtype=htype)
                        read += 1
                if isinstance(obj, h5d.DatasetID):
                    dtype = obj.dtype
                    shape = obj.shape
                    n = (int(np.prod(shape)) if shape is not None else 0) * dtype.itemsize
                    if shape is not None and n <= budget:
                        budget -= n
                        arr = value(shape, dtype)  # shape is not None: an array
                        if arr.size:
                            obj.read(h5s.ALL, h5s.ALL, arr, mtype=h5t.py_create(dtype))
                        read += 1
            except Exception:  # noqa: BLE001, S112 - not a crash: the next object
                continue
    return read


_PROBED: dict[tuple, str | None] = {}
#: probes started ahead (:func:`probe_ahead`) and not yet collected: file version ->
#: (child pid, read end of its pipe, time.monotonic() at its start)
_PENDING: dict[tuple, tuple[int, int, float]] = {}
_DROP_AT_EXIT: list[bool] = []  # [True] once :func:`_drop_pending` is registered with atexit


def _version_key(file: str) -> tuple | None:
    """(device, inode, size, mtime) of ``file``, None if it cannot be stat'ed."""
    try:
        st = os.stat(file)
    except OSError:
        return None
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


def _written_here(path: Path) -> None:
    """Record the file this process has just written and renamed into place as needing
    no corruption probe (:func:`probe_hdf5`): its current version is what this process
    wrote (a later change, a copy or a new file give another version key)."""
    key = _version_key(str(path))
    if key is not None:
        _PROBED[key] = None


def _start_probe(file: str) -> tuple[int, int, float] | None:
    """Fork the child that walks ``file`` (:func:`_walk`): (its pid, the read end of a pipe
    whose write end closes when it exits, its start time), or None where it cannot fork."""
    import faulthandler
    import time
    import warnings

    if not hasattr(os, "fork"):
        return None
    r, w = os.pipe()  # the child's end closes when it exits: the parent waits on that
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # fork of a threaded process
        try:
            pid = os.fork()
        except OSError:
            os.close(r)
            os.close(w)
            return None
    if pid == 0:  # the child: never returns
        code = 1
        try:
            os.close(r)
            faulthandler.disable()
            for sig in (signal.SIGSEGV, signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, signal.SIG_DFL)
            _walk(file)
            code = 0
        finally:
            os._exit(code)
    os.close(w)
    return pid, r, time.monotonic()


def _reap(pid: int) -> None:
    with contextlib.suppress(OSError):
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)


def _verdict(pid: int, r: int, t0: float) -> str | None:
    """Wait (until :data:`PROBE_TIMEOUT_S` after ``t0``) for the probe child ``pid``: why
    the file cannot be read safely, or None."""
    import select
    import time

    try:
        left = max(PROBE_TIMEOUT_S - (time.monotonic() - t0), 0.0)
        ready, _, _ = select.select([r], [], [], left)
        if not ready:
            _reap(pid)
            return f"reading its metadata did not finish within {PROBE_TIMEOUT_S:g} s"
        _, status = os.waitpid(pid, 0)
    except BaseException:  # an interrupt while waiting: no child left behind
        _reap(pid)
        raise
    finally:
        os.close(r)
    crashes = (signal.SIGSEGV, signal.SIGBUS, signal.SIGABRT, signal.SIGFPE, signal.SIGILL)
    if os.WIFSIGNALED(status) and os.WTERMSIG(status) in crashes:
        return (f"the HDF5 library crashed ({signal.Signals(os.WTERMSIG(status)).name}) "
                "reading it")
    return None


def probe_hdf5(file: str) -> str | None:
    """Why the HDF5 file cannot be read safely, or None.

    The HDF5 C library can crash the process (SIGSEGV) on corrupted metadata, which no
    Python code can catch: a byte-flipped file must be refused, not kill the stage. So a
    forked child walks the file first (:func:`_walk`); if it dies of a crash signal or does
    not finish within :data:`PROBE_TIMEOUT_S`, the file is corrupted. A Python error in the
    child is left to the reader (which reports it in-process); without fork, no probe. The
    verdict is kept per file version (device, inode, size, mtime) for the process; a walk
    started ahead for that version (:func:`probe_ahead`) is collected, not started again;
    a file this process wrote (:func:`atomic_paths`) is not walked while it is that
    version (stages chained in one process: the tests, the benchmarks, a user's script)."""
    key = _version_key(file)
    if key is None:
        return None
    if key in _PROBED:
        return _PROBED[key]
    job = _PENDING.pop(key, None) or _start_probe(file)
    if job is None:
        return None
    why = _verdict(*job)
    _PROBED[key] = why
    return why


def probe_ahead(paths: Sequence[str | Path | None]) -> None:
    """Start :func:`probe_hdf5`'s walks of the HDF5 files among ``paths`` without waiting
    for them (a stage's inputs, named before it loads its modules): the children walk the
    files, side by side, while the stage imports and reads its other inputs, and
    :func:`probe_hdf5` then only collects each verdict (30-100 ms per bundled artifact that
    were spent one after the other). At most :data:`PROBE_AHEAD_MAX` walks are pending at
    a time (the other files are probed when read, as always). Paths that are not regular
    HDF5 files, or were probed already, are left to the readers' own checks."""
    for path in paths:
        if len(_PENDING) >= PROBE_AHEAD_MAX:
            return
        if path is None:
            continue
        file = str(path)
        key = _version_key(file)
        if key is None or key in _PROBED or key in _PENDING or not os.path.isfile(file):
            continue
        try:
            if not h5py.is_hdf5(file):
                continue
        except READ_ERRORS:
            continue
        job = _start_probe(file)
        if job is None:
            return
        if not _DROP_AT_EXIT:
            import atexit

            atexit.register(_drop_pending)
            _DROP_AT_EXIT.append(True)
        _PENDING[key] = job


def _drop_pending() -> None:
    """Stop and reap the probes started ahead and never collected (a stage that ended
    before reading that input)."""
    while _PENDING:
        pid, r, _ = _PENDING.popitem()[1]
        _reap(pid)
        with contextlib.suppress(OSError):
            os.close(r)


def open_hdf5(path: str | Path, expected: str = "a rotor artifact") -> h5py.File:
    """Open ``path`` read-only as HDF5, or InputError saying why not (missing, a directory,
    not a regular file, empty, not HDF5, truncated or corrupted, unreadable)."""
    p = Path(path)
    file = str(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise InputError("file does not exist", file=file) from None
    except OSError as exc:
        raise InputError(f"cannot read the file ({exc.strerror})", file=file) from None
    if p.is_dir():
        raise InputError(f"is a directory; expected {expected} (an HDF5 file)", file=file)
    if not p.is_file():
        raise InputError(f"is not a regular file; expected {expected} (an HDF5 file)",
                         file=file)
    if st.st_size == 0:
        raise InputError(f"is empty (0 bytes); expected {expected} (an HDF5 file)", file=file)
    try:
        ok = h5py.is_hdf5(file)
    except READ_ERRORS as exc:
        raise InputError(f"cannot read the file ({exc})", file=file) from None
    if not ok:
        raise InputError(f"not an HDF5 file (corrupted, or another kind of file); expected "
                         f"{expected}", file=file)
    why = probe_hdf5(file)
    if why:
        raise InputError(f"{why}: the file is corrupted", file=file)
    try:
        return h5py.File(file, "r")
    except READ_ERRORS as exc:
        raise InputError(f"cannot open the HDF5 file ({exc}); it may be truncated or "
                         "corrupted", file=file) from None


def artifact_format(path: str | Path) -> str:
    """The ``format`` attribute of the HDF5 file at ``path`` ('' if it has none), or
    InputError if the file cannot be opened (see :func:`open_hdf5`)."""
    f = open_hdf5(path)
    try:
        with f:
            fmt = read_attr(f, "format", str, file=str(path), default="")
    except InputError:
        raise
    except READ_ERRORS as exc:
        raise InputError(f"cannot be read ({exc}): the file is corrupted",
                         file=str(path)) from None
    return fmt


def provenance_inputs(value: Any) -> list[dict[str, Any]] | None:
    """The provenance attribute ``inputs`` as a list of {path, sha256, format}, or None if it
    is not one (a tampered or foreign file)."""
    if not isinstance(value, str):
        return None
    try:
        items = json.loads(value or "[]")
    except ValueError:
        return None
    if not isinstance(items, list) or not all(
            isinstance(i, dict) and isinstance(i.get("path"), str)
            and isinstance(i.get("sha256"), str) for i in items):
        return None
    return items


def _attr_spec(kind: type | str, required: bool = True, **kw: Any) -> dict[str, Any]:
    return {"kind": kind, "required": required, **kw}


#: the attributes each format's writer always sets and its readers rely on, checked when the
#: artifact is opened: {format: {group ('' root, 'members/*' each child): {name: spec}}}
#: (``required=False``: checked only where present)
_MODEL_ATTRS: dict[str, dict[str, dict[str, Any]]] = {
    "": {"speed_min_hz": _attr_spec(float, False, low=0.0),
         "speed_max_hz": _attr_spec(float, False, low=0.0),
         "states": _attr_spec(int, False, low=1), "rig": _attr_spec(str, False),
         "model_name": _attr_spec(str, False)},
    "members/*": {"order": _attr_spec(int, low=0), "rotating": _attr_spec(bool),
                  "first_dof": _attr_spec(int, low=0)},
    "bearings": {"amplifier_bandwidth_hz": _attr_spec(float, False, low=0.0, low_open=True,
                                                      allow_nan=True),
                 "loop_delay_s": _attr_spec(float, False, low=0.0)},
    "singular_values": {"speed_hz": _attr_spec(float, False, low=0.0)},
    "identification": {"not_identifiable": _attr_spec(str, False)},
}
ATTRIBUTES: dict[str, dict[str, dict[str, dict[str, Any]]]] = {
    "rotor-model": _MODEL_ATTRS,
    "rotor-diagnosis": {**_MODEL_ATTRS,
                        "diagnosis": {"error_before": _attr_spec(float, low=0.0),
                                      "error_after": _attr_spec(float, low=0.0)}},
    "rotor-reduced": {"": {"kind": _attr_spec(str, choices=("second-order", "first-order")),
                           "method": _attr_spec(str), "cutoff_hz": _attr_spec(float, low=0.0),
                           "speed_ref_hz": _attr_spec(float, low=0.0),
                           "states": _attr_spec(int, low=1),
                           "states_full": _attr_spec(int, low=1),
                           "n_unstable": _attr_spec(int, False, low=0),
                           "notes": _attr_spec(str, False)}},
    "rotor-controller": {"": {"kind": _attr_spec(str), "verified": _attr_spec(bool),
                              "order": _attr_spec(int, low=0),
                              "dt": _attr_spec(float, low=0.0, low_open=True),
                              "model_states": _attr_spec(int, low=1),
                              "model_config_sha256": _attr_spec(str, False),
                              "reasons": _attr_spec(str, False),
                              "gamma": _attr_spec(float, False, allow_nan=True),
                              "iso14839_zone": _attr_spec(str, False,
                                                          choices=("A", "B", "C", "D"))},
                         "controller/discrete": {"dt": _attr_spec(float, False, low=0.0,
                                                                  low_open=True)}},
    "rotor-balance": {"": {"speed_hz": _attr_spec(float, low=0.0, low_open=True)}},
    "rotor-rundown": {"": {"controller": _attr_spec(str), "touchdown": _attr_spec(bool),
                           "max_speed_reached_hz": _attr_spec(float, low=0.0),
                           "touchdown_speed_hz": _attr_spec(float, low=0.0, allow_nan=True),
                           "max_current_a": _attr_spec(float, low=0.0),
                           "max_current_before_contact_a": _attr_spec(float, low=0.0),
                           "max_rotor_amplitude_m": _attr_spec(float, low=0.0),
                           "max_rotor_amplitude_before_contact_m": _attr_spec(float, low=0.0),
                           "summary": _attr_spec(str, False)}},
}


class Artifact:
    """A validated, read-only artifact. Use as a context manager.

    Opening checks the file (:func:`open_hdf5`), ``format`` (one of ``formats``),
    ``format_version`` (an integer 1..``max_version``) and the attributes :data:`ATTRIBUTES`
    lists for the format. Read datasets with :meth:`array` / :meth:`text` and attributes
    with :meth:`attr`. An error of the kinds h5py and numpy raise on malformed content
    (:data:`CONTENT_ERRORS`) that escapes the ``with`` block becomes an InputError naming
    the file: the block reads the artifact, so its content is not what the reader expects."""

    def __init__(self, path: str | Path, formats: str | tuple[str, ...],
                 max_version: int = 1):
        self.path = str(path)
        allowed = (formats,) if isinstance(formats, str) else tuple(formats)
        self.f = open_hdf5(self.path, f"a {' or '.join(allowed)} artifact")
        try:
            fmt = self.attr("format", str, default=None)
            if fmt is None:
                raise _error(f"attribute 'format' is missing: not a rotor artifact; this "
                             f"command needs {' or '.join(allowed)!r}", self.path, "format")
            if fmt not in allowed:
                raise _error(f"attribute 'format' is {fmt!r}; this command needs "
                             f"{' or '.join(allowed)!r}", self.path, "format")
            self.format = fmt
            self.version = self.attr("format_version", int, low=1, high=max_version)
            self._check_attributes(ATTRIBUTES.get(fmt, {}))
        except BaseException as exc:
            self.f.close()
            if isinstance(exc, READ_ERRORS) and not isinstance(exc, InputError):
                raise InputError(f"cannot be read ({exc}): the file is corrupted",
                                 file=self.path) from None
            raise

    def __enter__(self) -> Artifact:
        return self

    def __exit__(self, exc_type: type | None, exc: BaseException | None, tb: object) -> None:
        self.f.close()
        if isinstance(exc, CONTENT_ERRORS) and not isinstance(exc, InputError):
            raise InputError(f"cannot be read as a {self.format} artifact "
                             f"({type(exc).__name__}: {exc})", file=self.path) from None

    # -- attributes -------------------------------------------------------------------
    def _check_attributes(self, spec: dict[str, dict[str, dict[str, Any]]]) -> None:
        for grp, attrs in spec.items():
            if grp.endswith("/*"):
                parent = grp[:-2]
                node = self.node(parent, required=False, what="group")
                if not isinstance(node, h5py.Group):
                    continue
                targets = [(f"{parent}/{k}", node[k]) for k in node]
            else:
                node = self.node(grp, required=False, what="group") if grp else self.f
                targets = [(grp, node)] if node is not None else []
            for where, obj in targets:
                for name, s in attrs.items():
                    kw = {k: v for k, v in s.items() if k not in ("kind", "required")}
                    if not s["required"]:
                        kw["default"] = None
                    read_attr(obj, name, s["kind"], file=self.path, where=where, **kw)
        if "speed_max_hz" not in spec.get("", {}):
            return
        lo, hi = (self.attr(k, float, default=None) for k in ("speed_min_hz", "speed_max_hz"))
        if lo is not None and hi is not None and lo > hi:
            raise _error(f"speed_min_hz = {lo:g} > speed_max_hz = {hi:g}: the speed range "
                         "must run from min to max", self.path, "speed_max_hz")

    def attr(self, name: str, kind: type | str = float, *, group: str = "",
             default: Any = _MISSING, **kw: Any) -> Any:
        """Attribute ``name`` of the root (or of ``group``) checked by :func:`read_attr`."""
        obj = self.node(group, what="group") if group else self.f
        if default is _MISSING:
            return read_attr(obj, name, kind, file=self.path, where=group, **kw)
        return read_attr(obj, name, kind, file=self.path, where=group, default=default, **kw)

    def attrs(self) -> dict[str, Any]:
        """Every root attribute as Python values (text decoded, arrays kept)."""
        try:
            items = list(self.f.attrs.items())
        except READ_ERRORS as exc:
            raise InputError(f"the attributes cannot be read ({exc}): the file is corrupted",
                             file=self.path) from None
        return {_key(k): _plain(v, self.path, _key(k), f"attribute {_key(k)!r}")
                for k, v in items}

    # -- datasets ---------------------------------------------------------------------
    def node(self, name: str, required: bool = True,
             what: str = "dataset") -> h5py.HLObject | None:
        """The group or dataset at ``name`` (None if absent and not ``required``)."""
        try:
            if name not in self.f:
                if required:
                    raise _error(f"{what} /{name} is missing", self.path, f"/{name}")
                return None
            return self.f[name]
        except READ_ERRORS as exc:
            raise _error(f"{what} /{name} cannot be read ({exc}): the file is corrupted",
                         self.path, f"/{name}") from None

    def _dataset(self, name: str) -> h5py.Dataset:
        ds = self.node(name)
        if not isinstance(ds, h5py.Dataset):
            raise _error(f"/{name} is a group; expected a dataset", self.path, f"/{name}")
        return ds

    def _read(self, ds: h5py.Dataset, name: str) -> Any:
        try:
            return ds[()]
        except READ_ERRORS as exc:
            raise _error(f"dataset /{name} cannot be read ({exc}): the file is corrupted or "
                         "truncated", self.path, f"/{name}") from None

    def array(self, name: str, shape: tuple[int | None, ...] | None = None,
              finite: bool = True, *, kind: str | None = None,
              allow_empty: bool = True) -> np.ndarray:
        """Dataset ``name`` as an array, checked for presence, type, shape, size, finiteness.

        ``kind``: 'text' (returned as an object array of str), 'number' (bool, integer,
        real or complex), 'real' (no complex) or None: 'text' if the dataset's name is one
        of :data:`TEXT_NAMES`, 'number' if it is one of :data:`COMPLEX_NAMES`, else
        'real'. ``shape``: None for any, else one entry per dimension (None: any length).
        ``allow_empty=False`` refuses a zero-size array (a reader that reduces over the
        values needs one). ``finite``: refuse NaN / inf."""
        field = f"/{name}"
        last = name.rsplit("/", 1)[-1]
        want = kind or ("text" if last in TEXT_NAMES else
                        "number" if last in COMPLEX_NAMES else "real")
        if want not in ("text", "number", "real"):
            raise ValueError(f"Artifact.array: unknown kind {kind!r}")
        arr = np.asarray(self._read(self._dataset(name), name))
        stored = ("text" if arr.dtype.kind in "OSU" else
                  "number" if arr.dtype.kind in "biufc" else arr.dtype.str)
        if want == "text" and stored != "text":
            raise _error(f"dataset {field} holds {stored if stored != 'number' else 'numbers'}"
                         f" ({arr.dtype}); expected text", self.path, field)
        if want != "text" and stored != "number":
            raise _error(f"dataset {field} holds {'text' if stored == 'text' else stored} "
                         f"({arr.dtype}); expected {'real ' if want == 'real' else ''}numbers",
                         self.path, field)
        if want == "real" and arr.dtype.kind == "c":
            raise _error(f"dataset {field} holds complex numbers ({arr.dtype}); expected real "
                         "numbers", self.path, field)
        if shape is not None and (arr.ndim != len(shape) or any(
                s is not None and s != a for s, a in zip(shape, arr.shape, strict=False))):
            want_shape = "(" + ", ".join("N" if s is None else str(s) for s in shape) + \
                ("," if len(shape) == 1 else "") + ")"
            raise _error(f"dataset {field} has shape {arr.shape}; expected {want_shape}",
                         self.path, field)
        if arr.size == 0 and not allow_empty:
            raise _error(f"dataset {field} is empty (shape {arr.shape}); expected at least "
                         "one value", self.path, field)
        if want == "text":
            try:
                items = [x.decode() if isinstance(x, bytes) else str(x) for x in arr.ravel()]
            except UnicodeDecodeError:
                raise _error(f"dataset {field} holds bytes that are not UTF-8 text",
                             self.path, field) from None
            return np.array(items, dtype=object).reshape(arr.shape)
        if finite and arr.dtype.kind in "fc" and not np.all(np.isfinite(arr)):
            bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
            raise _error(f"dataset {field} has a non-finite value {_show(arr[bad])} at index "
                         f"{bad if len(bad) != 1 else bad[0]}; expected finite numbers",
                         self.path, field)
        return arr

    def text(self, name: str) -> str:
        """The scalar text dataset ``name`` (e.g. /config)."""
        field = f"/{name}"
        v = self._read(self._dataset(name), name)
        if isinstance(v, np.ndarray) and v.ndim == 0:
            v = v[()]
        if isinstance(v, bytes):
            return _decode(v, self.path, field, f"dataset {field}")
        if not isinstance(v, str):
            raise _error(f"dataset {field} holds {_show(v)}; expected one text", self.path,
                         field)
        return v


def summarize(path: str | Path) -> dict[str, Any]:
    """Kind, attributes and dataset list of any rotor artifact (for `rotor inspect`): reads
    what it can show, never the data; text that is not UTF-8 is shown with replacements."""
    file = str(path)

    def show(v: Any) -> Any:
        if isinstance(v, np.ndarray) and v.ndim == 0:
            v = v[()]
        if isinstance(v, bytes):
            return v.decode(errors="replace")
        if isinstance(v, str):
            return _printable(v)
        if isinstance(v, np.ndarray):
            return [show(x) for x in v.tolist()] if v.size <= 64 else \
                f"<array of shape {v.shape}, {v.dtype}>"
        if isinstance(v, np.generic):
            v = v.item()
        if isinstance(v, list):
            return [show(x) for x in v]
        if v is None or isinstance(v, bool | int | float | str):
            return v
        return str(v)  # complex, h5py.Empty, references: shown, and JSON-safe

    out: dict[str, Any] = {}
    f = open_hdf5(path)
    try:
        with f:
            out["attrs"] = {_key(k): show(v) for k, v in f.attrs.items()}
            items: list[str] = []

            def visit(name: str, obj: object) -> None:
                if isinstance(obj, h5py.Dataset):
                    units = show(obj.attrs.get("units", "?"))
                    items.append(_printable(f"/{name} {obj.shape} [{units}]"))

            f.visititems(visit)
            out["datasets"] = items
    except InputError:
        raise
    except READ_ERRORS as exc:
        raise InputError(f"cannot be read ({exc}): the file is corrupted or truncated",
                         file=file) from None
    return out


WriterFn = Callable[[h5py.File], None]
