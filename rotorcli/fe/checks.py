"""Checks of a rig's mesh and of its eigen-solution: refuse what cannot be computed, warn
about what is computed with fewer digits than it shows, report what is physics.

* size: more than MAX_DOF DOFs is refused before anything is assembled;
* mesh: an element LENGTH_REFUSE times shorter than a neighbour is refused (its stiffness,
  ~EI/l^3, swamps its neighbours' by that ratio cubed: the low modes drown in round-off);
  LENGTH_WARN times shorter is a warning;
* accuracy: each mode's estimated relative error (:func:`rotorcli.fe.modal.eigen_errors`)
  above WARN_ERROR is a warning, above REFUSE_ERROR (the frequency is not resolved) refused;
* symmetry: members with the same matrices, or mirror images of each other, must give the
  same frequencies (within MIRROR_RTOL);
* stability: modes with real positive eigenvalues (statically unstable, e.g. magnetic
  bearings' negative stiffness stronger than what holds the shaft) are reported.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..config import Rig
from ..errors import InputError
from .modal import Modes, member_matrices

MAX_DOF = 8000  # 2,000 nodes: dense model storage is 8 n^2 doubles (4 GB) for other stages
LENGTH_REFUSE = 1e4
LENGTH_WARN = 1e3
WARN_ERROR = 1e-6
REFUSE_ERROR = 1e-2
MIRROR_RTOL = 1e-6


def check_size(rig: Rig, file: str | None = None) -> int:
    """The rig's DOF count; InputError when above MAX_DOF."""
    n_dof = 4 * sum(m.n_elements + 1 for m in rig.members)
    if n_dof > MAX_DOF:
        raise InputError(
            f"the model has {n_dof} DOFs ({n_dof // 4} nodes); allowed: up to {MAX_DOF} DOFs "
            f"({MAX_DOF // 4} nodes). Reduce the mesh (fewer or longer elements, a larger "
            "`repeat` length): Hermite beam elements converge fast, a few dozen per member "
            "give frequencies to 1e-6", file=file, field="members")
    return n_dof


def element_lengths(rig: Rig, member_index: int) -> np.ndarray:
    """(n_elements,) lengths, m, of a member's elements with ``repeat`` expanded."""
    m = rig.members[member_index]
    return np.concatenate([np.full(e.repeat, e.length) for e in m.elements])


def short_elements(rig: Rig) -> list[tuple[int, int, float, float]]:
    """(member index, element index (1-based), length m, ratio) of elements more than
    LENGTH_WARN times shorter than a neighbour."""
    out = []
    for i in range(len(rig.members)):
        ln = element_lengths(rig, i)
        if len(ln) < 2:
            continue
        nb = np.maximum(np.concatenate([[0.0], ln[:-1]]), np.concatenate([ln[1:], [0.0]]))
        ratio = nb / ln
        out += [(i, int(j) + 1, float(ln[j]), float(ratio[j]))
                for j in np.nonzero(ratio >= LENGTH_WARN)[0]]
    return out


def _short_text(rig: Rig, item: tuple[int, int, float, float]) -> str:
    i, j, length, ratio = item
    return (f"element {j} of member {rig.members[i].name} is {length:.3g} m long, "
            f"{ratio:.1e} times shorter than its neighbour: merge it into a neighbour")


def fine_mesh_hint(rig: Rig, ratio: float = 200.0) -> str:
    """A hint naming members whose length is more than ``ratio`` times their shortest
    element's: the round-off of their low frequencies grows as that ratio^4 (a 1,000-element
    rotor: about 1e-3 on its first mode)."""
    out = []
    for i, m in enumerate(rig.members):
        ln = element_lengths(rig, i)
        if ln.size and ln.sum() / ln.min() > ratio:
            out.append(f"member {m.name} has {ln.size} elements down to {ln.min():.3g} m, "
                       f"{ln.sum() / ln.min():.0f} times shorter than the member: a few dozen "
                       "elements resolve its low modes better")
    return "; ".join(out)


def check_mesh(rig: Rig, file: str | None = None) -> list[str]:
    """Warnings about the mesh; InputError for an element LENGTH_REFUSE times too short."""
    warnings = []
    for item in short_elements(rig):
        i, j, _, ratio = item
        if ratio >= LENGTH_REFUSE:
            raise InputError(_short_text(rig, item) + " (its stiffness would swamp the "
                             "frequencies in round-off)", file=file,
                             field=f"members[{i}].elements")
        warnings.append(_short_text(rig, item) + ": frequencies may lose digits")
    return warnings


def check_accuracy(what: str, modes: Modes, hint: str = "") -> list[str]:
    """Warnings for modes of ``what`` (e.g. 'member rotor') whose estimated error exceeds
    WARN_ERROR; InputError when a mode's frequency is not resolved (above REFUSE_ERROR)."""
    if modes.error is None:
        return []
    # the reported modes: with a natural frequency or growing (reported as unstable: a
    # round-off artefact must not pass for an instability), not rigid; overdamped decaying
    # modes are not reported
    err = np.where((modes.oscillatory | modes.unstable) & ~modes.rigid, modes.error, 0.0)
    if not np.any(err > WARN_ERROR):
        return []
    k = int(np.argmax(err))
    f = modes.frequency_hz[k]
    text = (f"{what}: mode {k + 1} ({f:.4g} Hz) is resolved to about {err[k]:.1e} relative "
            "only: the stiffness and mass matrices span too many orders of magnitude for "
            "double precision")
    if hint:
        text += f" ({hint})"
    if err[k] > REFUSE_ERROR:
        raise InputError(text + ". Check the materials' E and density and the support "
                         "stiffnesses for unit mistakes, and merge very short elements")
    return [text]


def mirror_pairs(model) -> list[tuple[str, str]]:
    """Pairs of members whose M, C and K are equal (to 1e-12 relative) as listed or with the
    node order reversed (slopes change sign): they must have the same frequencies."""
    mats = {m.name: [_dense(A) for A in member_matrices(model, m.name)]
            for m in model.members}
    names = list(mats)
    out = []
    for a_i, a in enumerate(names):
        for b in names[a_i + 1:]:
            if mats[a][0].shape == mats[b][0].shape and _same(mats[a], mats[b]):
                out.append((a, b))
    return out


def _dense(A) -> np.ndarray:
    return A.toarray() if sp.issparse(A) else np.asarray(A)


def _reversal(n: int) -> np.ndarray:
    """(n, n) map of a member's DOFs onto the same member listed from its other end."""
    nodes = n // 4
    T = np.zeros((n, n))
    for i in range(nodes):
        j = nodes - 1 - i
        for d, sign in enumerate((1.0, 1.0, -1.0, -1.0)):  # x, y, theta, phi
            T[4 * j + d, 4 * i + d] = sign
    return T


def _same(A: list[np.ndarray], B: list[np.ndarray]) -> bool:
    def close(x, y):
        scale = max(np.abs(x).max(initial=0.0), np.abs(y).max(initial=0.0), 1e-300)
        return np.abs(x - y).max(initial=0.0) <= 1e-12 * scale

    if all(close(a, b) for a, b in zip(A, B, strict=True)):
        return True
    if A[0].shape[0] > 400:  # a dense reversal map would be large; compare as listed only
        return False
    T = _reversal(A[0].shape[0])
    return all(close(T @ a @ T.T, b) for a, b in zip(A, B, strict=True))


def check_mirrors(model, members: dict[str, Modes]) -> list[str]:
    """Warnings where mirror or identical members' frequencies differ beyond MIRROR_RTOL."""
    out = []
    for a, b in mirror_pairs(model):
        fa, fb = (_flexible(members[x]) for x in (a, b))
        k = min(len(fa), len(fb))
        if k == 0:
            continue
        rel = np.abs(fa[:k] - fb[:k]) / np.maximum(np.maximum(fa[:k], fb[:k]), 1e-300)
        if rel.max() > MIRROR_RTOL:
            j = int(np.argmax(rel))
            out.append(f"members {a} and {b} are mirror images (identical matrices) but their "
                       f"mode {j + 1} differs: {fa[j]:.6g} vs {fb[j]:.6g} Hz ({rel[j]:.1e} "
                       "relative): the eigen-solution has lost digits")
    return out


def _flexible(m: Modes) -> np.ndarray:
    ok = m.oscillatory & ~m.rigid
    return np.sort(m.frequency_hz[ok])


def check_stability(modes: Modes) -> list[str]:
    """Warnings about growing modes (Re lambda > 0) of the coupled system at rest."""
    grows = modes.unstable
    if not grows.any():
        return []
    lam = modes.eigenvalues[grows]
    real = np.abs(lam.imag) == 0
    kind = ("statically unstable (divergence: real positive eigenvalues)" if real.all()
            else "unstable (growing modes)")
    return [f"the rig is {kind} at rest with the magnetic bearings' open-loop negative "
            f"stiffness: {int(grows.sum())} mode(s), growth rates "
            + ", ".join(f"{v:.4g}" for v in np.sort(lam.real)[::-1][:6])
            + " 1/s; they are not natural frequencies nor critical speeds (a controller "
            "must stabilise them)"]
