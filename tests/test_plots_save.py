"""plots.save_png: the tight crop of ``savefig(bbox_inches="tight")`` from one drawing."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

from rotorcli import plots
from rotorcli.plots import plt, save_png


def _lines() -> Figure:
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6, 4), sharex=True)
    x = np.linspace(0.0, 150.0, 400)
    for k in range(3):
        a1.plot(x, np.sin(x / (10 + 5 * k)), label=f"x{k}")
        a2.plot(x, np.cos(x / (7 + 3 * k)))
    a1.legend()
    a1.set_title("spin-up")
    a2.set_xlabel("rotor speed (Hz)")
    fig.tight_layout()
    return fig


def _mesh() -> Figure:
    fig, ax = plt.subplots(figsize=(5, 3.5))
    z = np.add.outer(np.sin(np.linspace(0, 6, 60)), np.cos(np.linspace(0, 4, 80)))
    m = ax.pcolormesh(z, shading="auto")
    fig.colorbar(m, ax=ax, label="amplitude (um)")
    ax.set_ylabel("speed (Hz)")
    return fig


def _pixels(path) -> tuple[np.ndarray, tuple]:
    im = Image.open(path)
    return np.asarray(im.convert("RGBA")).astype(int), im.info.get("dpi")


@pytest.mark.parametrize("make", [_lines, _mesh])
def test_same_png_as_savefig_tight_from_one_draw(make, tmp_path, monkeypatch):
    """Same size (to 1 px), dpi and Software metadata as savefig's tight PNG, the pixels the
    same but for the sub-pixel shift of the crop's corner; the figure drawn once."""
    ref = tmp_path / "ref.png"
    make().savefig(ref, format="png", dpi=110, bbox_inches="tight")
    draws = []
    draw = Figure.draw

    def counted(self, renderer):
        draws.append(1)
        return draw(self, renderer)

    monkeypatch.setattr(Figure, "draw", counted)
    out = save_png(make(), tmp_path / "new.png")
    assert len(draws) == 1
    (x, dx), (y, dy) = _pixels(ref), _pixels(out)
    assert abs(x.shape[0] - y.shape[0]) <= 1 and abs(x.shape[1] - y.shape[1]) <= 1
    assert dx == dy and dx[0] == pytest.approx(110, abs=0.01)
    assert Image.open(ref).info.get("Software") == Image.open(out).info.get("Software")
    h, w = min(x.shape[0], y.shape[0]), min(x.shape[1], y.shape[1])
    d = np.abs(x[:h, :w] - y[:h, :w])
    assert d.mean() < 6.0  # of 255: anti-aliased edges moved by < 0.5 px
    assert np.mean(d.max(axis=2) > 128) < 0.02
    # the crop is where savefig's is: moved by a whole pixel either way it differs more
    for dy, dx in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        a = x[max(dy, 0):h + min(dy, 0), max(dx, 0):w + min(dx, 0)]
        b = y[max(-dy, 0):h + min(-dy, 0), max(-dx, 0):w + min(-dx, 0)]
        assert np.abs(a - b).mean() > d.mean(), (dy, dx)


def test_artist_outside_the_figure_falls_back_to_savefig(tmp_path, monkeypatch):
    """A legend placed beyond the figure's edge: the tight box grows the canvas, which a
    crop of the drawn figure cannot; save_png then writes savefig's PNG."""
    def make():
        fig, ax = plt.subplots(figsize=(4, 3))
        ax.plot([0, 1], [0, 1], label="a long legend entry")
        ax.legend(loc="upper left", bbox_to_anchor=(1.3, 1.0))
        return fig

    assert plots.tight_crop(make(), 110) is None
    ref = tmp_path / "ref.png"
    make().savefig(ref, format="png", dpi=110, bbox_inches="tight")
    out = save_png(make(), tmp_path / "new.png")
    np.testing.assert_array_equal(_pixels(out)[0], _pixels(ref)[0])
