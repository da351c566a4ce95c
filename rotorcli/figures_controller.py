"""Figures of a controller artifact: Figure 7.7 (rotor response to the unbalance disturbance,
open loop, closed loop and the eq. 7.12 target), the predicted unbalance response over speed
(Figures 7.20, 7.27) and the current it needs."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from .artifacts import Artifact  # noqa: E402
from .plots import save_png  # noqa: E402


def response_figure(f_hz: np.ndarray, open_abs_d: np.ndarray, closed_abs_d: np.ndarray,
                    kind: str, target: np.ndarray | None = None) -> Figure:
    """Figure 7.7: |absolute rotor displacement / rotor force| per axis, open and closed."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.semilogy(f_hz, np.abs(open_abs_d[:, 0]), label="open loop")
    ax.semilogy(f_hz, np.abs(closed_abs_d[:, 0]), "--", label=f"closed loop ({kind})")
    if target is not None:
        ax.semilogy(f_hz, target, ":", color="k", label="target, eq. 7.12")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("rotor displacement / force (m/N), axis 1")
    ax.set_title("Rotor response to a force on the rotor at the bearing")
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    return fig


def unbalance_figure(speed_hz: np.ndarray, open_m: np.ndarray, closed_m: np.ndarray,
                     current_a: np.ndarray, kind: str, axes: list[str]) -> Figure:
    """Figures 7.20 / 7.27: predicted (linear) unbalance response and control current."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True)
    for j, ax in enumerate(axes):
        a1.semilogy(speed_hz, 1e6 * open_m[:, j], color=f"C{j}", alpha=0.5,
                    label=f"{ax} open loop")
        a1.semilogy(speed_hz, 1e6 * closed_m[:, j], "--", color=f"C{j}", label=f"{ax} {kind}")
        a2.plot(speed_hz, np.abs(current_a[:, j]), color=f"C{j}", label=ax)
    a1.set_ylabel("rotor 1x amplitude (um)")
    a1.set_title(f"Predicted unbalance response, open loop against {kind}")
    a1.legend(fontsize=7, ncol=2)
    a2.set_ylabel("control current amplitude (A)")
    a2.set_xlabel("rotor speed (Hz)")
    a2.legend(fontsize=7)
    for a in (a1, a2):
        a.grid(alpha=0.3, which="both")
    return fig


def controller_figures(path: str | Path, outdir: str | Path) -> list[Path]:
    """Write ``<stem>.response.png`` and ``<stem>.unbalance.png`` into ``outdir``."""
    out, stem = Path(outdir), Path(path).stem
    with Artifact(path, "rotor-controller") as art:
        kind = str(art.attrs().get("kind", "controller"))
        axes = [str(a) for a in art.array("controller/axes")]
        f = art.array("verification/response/frequency_hz")
        oa = art.array("verification/response/open_abs_d")
        ca = art.array("verification/response/closed_abs_d")
        target = None
        if kind == "hinf":
            s = 2j * np.pi * f
            target = np.abs(1.73e-7 * (s + 900) / (s + 60))
        written = [save_png(response_figure(f, oa, ca, kind, target),
                            out / f"{stem}.response.png")]
        if "verification/unbalance" in art.f:
            written.append(save_png(unbalance_figure(
                art.array("verification/unbalance/speed_hz"),
                art.array("verification/unbalance/open"),
                art.array("verification/unbalance/closed"),
                art.array("verification/unbalance/current"), kind, axes),
                out / f"{stem}.unbalance.png"))
    return written
