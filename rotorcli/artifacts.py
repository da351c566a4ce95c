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
import hashlib
import json
import os
import shlex
import subprocess
import sys
import tempfile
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


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``target`` (same folder, hidden name ``.NAME.XXXX.tmp``,
    so no glob for ``*.h5`` or ``*.png`` takes it for an output) that becomes ``target`` when
    the block completes: the file gets :func:`new_file_mode` and is renamed over ``target``.
    If the block raises, the temporary file is removed and ``target`` is left as it was.
    Writers name the file format explicitly (the temporary name has no telling suffix)."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, new_file_mode())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_paths(targets: Sequence[str | Path]) -> Iterator[list[Path]]:
    """:func:`atomic_path` for the several outputs of one stage: yields their temporary
    paths; all are renamed into place when the block completes, none if it raises."""
    with contextlib.ExitStack() as stack:
        yield [stack.enter_context(atomic_path(t)) for t in targets]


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
def atomic_h5(path: str | Path, fmt: str, version: int,
              prov: dict[str, Any]) -> Iterator[h5py.File]:
    """Open a temporary HDF5 file that becomes ``path`` only if the block completes."""
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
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


class Artifact:
    """A validated, read-only artifact. Use as a context manager."""

    def __init__(self, path: str | Path, formats: str | tuple[str, ...],
                 max_version: int = 1):
        self.path = str(path)
        allowed = (formats,) if isinstance(formats, str) else formats
        if not Path(path).exists():
            raise InputError("file does not exist", file=self.path)
        if not h5py.is_hdf5(self.path):
            raise InputError("not an HDF5 file (corrupted or another kind of file); expected "
                             f"a {' or '.join(allowed)} artifact", file=self.path)
        try:
            self.f = h5py.File(self.path, "r")
        except OSError as exc:
            raise InputError(f"cannot open the HDF5 file ({exc}); it may be truncated",
                             file=self.path) from None
        fmt = self.f.attrs.get("format")
        fmt = fmt.decode() if isinstance(fmt, bytes) else fmt
        if fmt not in allowed:
            self.f.close()
            raise InputError(
                f"attribute 'format' is {fmt!r}; this command needs {' or '.join(allowed)!r}",
                file=self.path)
        self.format = str(fmt)
        ver = self.f.attrs.get("format_version")
        if ver is None or int(ver) < 1 or int(ver) > max_version:
            self.f.close()
            raise InputError(f"attribute 'format_version' is {ver!r}; supported: 1..{max_version}",
                             file=self.path)
        self.version = int(ver)

    def __enter__(self) -> Artifact:
        return self

    def __exit__(self, *exc: object) -> None:
        self.f.close()

    def array(self, name: str, shape: tuple[int | None, ...] | None = None,
              finite: bool = True) -> np.ndarray:
        """Dataset ``name`` as an array, checked for presence, shape and finiteness."""
        if name not in self.f:
            raise InputError(f"dataset /{name} is missing", file=self.path)
        try:
            data = self.f[name][()]
        except (OSError, KeyError) as exc:
            raise InputError(f"dataset /{name} cannot be read ({exc})", file=self.path) from None
        arr = np.asarray(data)
        if arr.dtype.kind == "O" or arr.dtype.kind == "S":
            return np.array([x.decode() if isinstance(x, bytes) else str(x) for x in arr.ravel()],
                            dtype=object).reshape(arr.shape)
        if shape is not None:
            if arr.ndim != len(shape) or any(s is not None and s != a
                                             for s, a in zip(shape, arr.shape, strict=True)):
                raise InputError(f"dataset /{name} has shape {arr.shape}, expected {shape}",
                                 file=self.path)
        if finite and arr.dtype.kind in "fc" and not np.all(np.isfinite(arr)):
            bad = np.argwhere(~np.isfinite(arr))[0]
            raise InputError(f"dataset /{name} has a non-finite value at index {tuple(bad)}",
                             file=self.path)
        return arr

    def text(self, name: str) -> str:
        if name not in self.f:
            raise InputError(f"dataset /{name} is missing", file=self.path)
        v = self.f[name][()]
        return v.decode() if isinstance(v, bytes) else str(v)

    def attrs(self) -> dict[str, Any]:
        return {k: (v.decode() if isinstance(v, bytes) else v) for k, v in self.f.attrs.items()}


def summarize(path: str | Path) -> dict[str, Any]:
    """Kind, attributes and dataset list of any rotor artifact (for `rotor inspect`)."""
    if not h5py.is_hdf5(str(path)):
        raise InputError("not an HDF5 file", file=str(path))
    out: dict[str, Any] = {}
    with h5py.File(path, "r") as f:
        out["attrs"] = {k: (v.decode() if isinstance(v, bytes) else
                            v.tolist() if isinstance(v, np.ndarray) else v)
                        for k, v in f.attrs.items()}
        items: list[str] = []

        def visit(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset):
                items.append(f"/{name} {obj.shape} [{obj.attrs.get('units', '?')}]")

        f.visititems(visit)
        out["datasets"] = items
    return out


WriterFn = Callable[[h5py.File], None]
