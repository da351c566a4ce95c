"""`rotor info`: tool and library versions and the thread pools this stage policy gives
(what a bug report needs)."""

from __future__ import annotations

import typer

from . import app
from .common import JSON_OPTION, emit_json, handle_errors


@app.command()
@handle_errors
def info(json_out: bool = JSON_OPTION) -> None:
    """Print the tool version, git commit, Python and library versions, and the BLAS/OpenMP
    thread pools under the thread policy (`rotor --threads N info` shows an override)."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    from .. import __version__
    from ..artifacts import git_commit
    from ..threads import pool_info

    libs = {}
    for name in ("numpy", "scipy", "numba", "control", "slycot", "h5py", "matplotlib"):
        try:
            libs[name] = version(name)
        except PackageNotFoundError:
            libs[name] = None
    pools = pool_info()
    out = {"tool_version": __version__, "git_commit": git_commit() or "unknown",
           "python": platform.python_version(), "machine": platform.machine(),
           "libraries": libs, "thread_pools": pools}
    typer.echo(f"rotor {__version__} ({out['git_commit']}), Python {out['python']} on "
               f"{out['machine']}")
    typer.echo("  " + ", ".join(f"{k} {v}" for k, v in libs.items()))
    for p in pools:
        typer.echo(f"  {p['internal_api']} {p['version']} ({p['prefix']}): "
                   f"{p['num_threads']} thread(s)")
    if json_out:
        emit_json(out)
