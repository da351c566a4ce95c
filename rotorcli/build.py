"""Stage `build`: rig YAML -> finite-element model artifact with its modal properties.

``build_model(rig)`` does the computing and returns a :class:`BuildResult`; ``write_model``
stores it; ``summary`` is the JSON the CLI prints. Nothing here draws.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import h5py
import numpy as np

from .artifacts import atomic_h5, write_array, write_text
from .config import Rig
from .fe import checks
from .fe.assembly import Model, assemble
from .fe.modal import Campbell, Modes, campbell, coupled_modes, member_modes
from .fe.model_io import save_model
from .fe.response import max_singular_value, orbit_radii, rms_over_nodes, unbalance_response
from .fe.sparse import DENSE_MAX_DOF

FORMAT = "rotor-model"
VERSION = 1

Progress = Callable[[str, int, int], None]


@dataclass
class UnbalanceCase:
    """Steady unbalance response over speed for one coupling state."""

    couplings: str  # 'active' | 'all' | 'none'
    rms_rotor_m: np.ndarray  # (s,) RMS over rotor nodes of orbit major semi-axis
    node_major_m: np.ndarray  # (s, rotor nodes)


@dataclass
class BuildResult:
    rig: Rig
    config_text: str
    model: Model
    members: dict[str, Modes]
    coupled: Modes
    campbell: Campbell
    response_speeds_hz: np.ndarray
    unbalance: dict[str, UnbalanceCase] = field(default_factory=dict)
    sv_freqs_hz: np.ndarray | None = None
    sv_speed_hz: float = 0.0
    sv: dict[str, np.ndarray] = field(default_factory=dict)
    # what the checks of rotorcli.fe.checks found: one line each, printed on stderr by the
    # CLI and stored in the artifact (/warnings)
    warnings: list[str] = field(default_factory=list)

    @property
    def states(self) -> int:
        return 2 * self.model.n_dof


def _noop(stage: str, i: int, n: int) -> None:
    pass


def build_model(rig: Rig, config_text: str = "", progress: Progress = _noop,
                model: Model | None = None, file: str | None = None) -> BuildResult:
    """Assemble ``rig`` and compute modes, Campbell data, unbalance response and SVs.

    ``model``: an already assembled model of ``rig`` to analyse instead (e.g. identified
    matrices, :mod:`rotorcli.identify`). Above DENSE_MAX_DOF DOFs the model is assembled
    sparse and solved with the sparse / reduced-basis solvers. The mesh, the accuracy of
    every mode, mirror members and static stability are checked (:mod:`rotorcli.fe.checks`):
    InputError (exit 2) where the frequencies cannot be resolved, a warning otherwise.
    ``file``: the config's path, for error messages."""
    warnings = checks.check_mesh(rig, file)
    if model is None:
        n_dof = checks.check_size(rig, file)
        model = assemble(rig, sparse=n_dof > DENSE_MAX_DOF)
    a = rig.analysis
    progress("modes", 0, 1)
    members, coupled = _modes(rig, model, warnings)
    progress("modes", 1, 1)

    # the singular values (LAPACK, GIL released) on a second thread beside Campbell and the
    # unbalance response; its notes are appended after theirs, in the serial order
    with ThreadPoolExecutor(max_workers=1) as pool:
        sv_job = pool.submit(_singular_values, rig, model)
        sr = rig.speed_range
        speeds = np.linspace(sr.min, sr.max, a.campbell_speeds)
        camp = campbell(model, speeds, a.n_modes)
        progress("campbell", 1, 1)

        rmax = a.response_max_hz if a.response_max_hz is not None else sr.max
        rspeeds = np.linspace(min(sr.min, rmax), rmax, a.response_speeds)
        result = BuildResult(rig, config_text, model, members, coupled, camp, rspeeds,
                             warnings=warnings)
        if rig.unbalance:
            _unbalance(rig, model, result)
            progress("unbalance", 1, 1)
        sv = sv_job.result()
    if sv is not None:
        result.sv_freqs_hz, result.sv_speed_hz, result.sv, notes = sv
        result.warnings += notes
        if result.sv:
            progress("singular values", 1, 1)
    return result


def _modes(rig: Rig, model: Model, warnings: list[str]) -> tuple[dict[str, Modes], Modes]:
    """Members' and coupled modes at rest, checked; warnings appended to ``warnings``."""
    n = rig.analysis.n_modes
    hint = "; ".join([checks._short_text(rig, s) for s in checks.short_elements(rig)]
                     + ([h] if (h := checks.fine_mesh_hint(rig)) else []))
    members = {}
    for m in model.members:
        members[m.name] = member_modes(model, m.name, n)
        warnings += checks.check_accuracy(f"member {m.name}", members[m.name], hint)
    coupled = coupled_modes(model, 0.0, n)
    warnings += checks.check_accuracy("coupled system", coupled, hint)
    warnings += checks.check_mirrors(model, members)
    warnings += checks.check_stability(coupled)
    return members, coupled


def _nonzero(A) -> bool:
    return bool(A.count_nonzero()) if hasattr(A, "count_nonzero") else bool(np.any(A))


def _unbalance(rig: Rig, model: Model, result: BuildResult) -> None:
    ub = [(u.node, u.mass * u.radius, u.phase) for u in rig.unbalance]
    cases = {"declared": "active"}
    if _nonzero(model.K_inactive) or _nonzero(model.C_inactive):
        cases["all_couplings_on"] = "all"
    if _nonzero(model.K_active) or _nonzero(model.C_active):
        cases["couplings_off"] = "none"
    rotor = model.rotor
    first = rotor.first_dof + 4 * np.arange(len(rotor.nodes))
    for name, cpl in cases.items():
        Q = unbalance_response(model, result.response_speeds_hz, ub,
                               couplings=cpl)  # type: ignore[arg-type]
        major, _ = orbit_radii(Q, first)
        result.unbalance[name] = UnbalanceCase(cpl, rms_over_nodes(Q, model), major)


def _singular_values(rig: Rig, model: Model
                     ) -> tuple[np.ndarray, float, dict[str, np.ndarray], list[str]] | None:
    """(frequencies (f,) Hz, speed Hz, {'rotor_alone', 'coupled'}: largest singular value
    (f,) m/N, notes) of the analysis section's singular-value sweep; None if it asks for
    none (sv_max_hz <= 0)."""
    a, sr = rig.analysis, rig.speed_range
    fmax = a.sv_max_hz if a.sv_max_hz is not None else sr.max
    if fmax <= 0:
        return None
    freqs = np.linspace(fmax / a.sv_points, fmax, a.sv_points)
    sv_speed = a.sv_speed if a.sv_speed is not None else sr.max
    notes: list[str] = []
    sv = {"rotor_alone": max_singular_value(model, freqs, sv_speed, rotor_alone=True,
                                            notes=notes)}
    if len(model.members) > 1:
        sv["coupled"] = max_singular_value(model, freqs, sv_speed, rotor_alone=False,
                                           couplings="all", notes=notes)
    return freqs, sv_speed, sv, notes


def _write_modes(g: h5py.Group, m: Modes) -> None:
    write_array(g, "frequency_hz", m.frequency_hz, "Hz")
    write_array(g, "damping_ratio", m.damping_ratio, "1")
    write_array(g, "eigenvalues", m.eigenvalues, "rad/s")
    write_array(g, "plane", np.array(m.plane, dtype=object), "1")
    write_array(g, "whirl", np.array(m.whirl, dtype=object), "1")
    write_array(g, "shapes", m.shapes, "1", note="columns are unit-norm DOF vectors")


def write_model(result: BuildResult, path: str, prov: dict) -> None:
    """Write the model artifact atomically."""
    with atomic_h5(path, FORMAT, VERSION, prov) as f:
        write_text(f, "config", result.config_text)
        write_array(f, "warnings", np.array(result.warnings, dtype=object), "text",
                    note="what the checks of rotorcli.fe.checks found (empty: nothing)")
        f.attrs["rig"] = result.rig.name
        f.attrs["states"] = result.states
        save_model(f, result.model)
        sr = result.rig.speed_range
        f.attrs["speed_min_hz"] = sr.min
        f.attrs["speed_max_hz"] = sr.max
        modal = f.create_group("modal")
        for name, m in result.members.items():
            _write_modes(modal.require_group(f"members/{name}"), m)
        _write_modes(modal.create_group("coupled"), result.coupled)
        c = f.create_group("campbell")
        write_array(c, "speeds_hz", result.campbell.speeds_hz, "Hz")
        write_array(c, "frequency_hz", result.campbell.frequency_hz, "Hz")
        write_array(c, "damping_ratio", result.campbell.damping_ratio, "1")
        write_array(c, "whirl", result.campbell.whirl.astype(object), "1")
        write_array(c, "rotor_fraction", result.campbell.rotor_fraction, "1")
        crit = result.campbell.critical_speeds()
        write_array(c, "critical_speeds_hz", np.array([s for s, _ in crit]), "Hz")
        write_array(c, "critical_whirl", np.array([w for _, w in crit], dtype=object), "1")
        if result.unbalance:
            u = f.create_group("unbalance")
            write_array(u, "speeds_hz", result.response_speeds_hz, "Hz")
            for name, case in result.unbalance.items():
                g = u.create_group(name)
                g.attrs["couplings"] = case.couplings
                write_array(g, "rms_rotor_m", case.rms_rotor_m, "m")
                write_array(g, "node_major_m", case.node_major_m, "m",
                            note="orbit major semi-axis at each rotor node")
        if result.sv_freqs_hz is not None:
            s = f.create_group("singular_values")
            s.attrs["speed_hz"] = result.sv_speed_hz
            write_array(s, "frequency_hz", result.sv_freqs_hz, "Hz")
            for name, v in result.sv.items():
                write_array(s, name, v, "m/N (mixed: rotations rad/N m)")


def _distinct(freqs: np.ndarray, rtol: float = 1e-4) -> list[float]:
    out: list[float] = []
    for f in np.sort(freqs):
        if not out or abs(f - out[-1]) > rtol * max(f, 1e-9):
            out.append(float(f))
    return out


def _distinct_damping(freqs: np.ndarray, zeta: np.ndarray, rtol: float = 1e-4) -> list[float]:
    """The damping ratio of each of :func:`_distinct`'s frequencies (same order and length):
    that of the first mode (in frequency order) at each distinct frequency."""
    out: list[float] = []
    last = None
    for i in np.argsort(freqs, kind="stable"):
        f = float(freqs[i])
        if last is None or abs(f - last) > rtol * max(f, 1e-9):
            out.append(round(float(zeta[i]), 5))
            last = f
    return out


def oscillatory(m: Modes) -> np.ndarray:
    """Mask of the modes that have a natural frequency: underdamped or rigid-body (0 Hz);
    not overdamped nor growing ones (real eigenvalues: :attr:`Modes.oscillatory`)."""
    return m.oscillatory & ((m.damping_ratio < 1.0) | m.rigid)


def summary(result: BuildResult) -> dict:
    """The `--json` object: states, members' and coupled natural frequencies, and more."""
    members = {}
    for name, m in result.members.items():
        ok = oscillatory(m)
        f, planes = m.frequency_hz[ok], [p for p, k in zip(m.plane, ok, strict=True) if k]
        members[name] = {
            "natural_frequencies_hz": [round(v, 4) for v in _distinct(f)],
            "by_plane_hz": {p: [round(float(v), 4) for v, q in zip(f, planes, strict=True)
                                if q == p] for p in ("x", "y", "xy") if p in planes},
            # one per natural frequency above (x/y pairs of one frequency: the first's)
            "damping_ratio": _distinct_damping(f, m.damping_ratio[ok]),
        }
    out = {
        "states": result.states,
        "members": members,
        "coupled_natural_frequencies_hz": [
            round(f, 4) for f in
            _distinct(result.coupled.frequency_hz[oscillatory(result.coupled)])],
        "critical_speeds_hz": [{"speed_hz": round(s, 3), "whirl": w}
                               for s, w in result.campbell.critical_speeds()],
    }
    unstable = result.coupled.unstable
    if unstable.any():
        out["unstable_modes"] = [{"growth_rate_1_s": round(float(v.real), 4),
                                  "frequency_hz": round(float(abs(v.imag)) / (2 * np.pi), 4)}
                                 for v in result.coupled.eigenvalues[unstable]]
    rigid = int(result.coupled.rigid.sum())
    if rigid:
        out["rigid_body_modes"] = rigid
    if result.warnings:
        out["warnings"] = list(result.warnings)
    if result.unbalance:
        out["unbalance_peak"] = {
            name: {"speed_hz": round(float(result.response_speeds_hz[np.argmax(c.rms_rotor_m)]), 3),
                   "rms_rotor_m": float(c.rms_rotor_m.max())}
            for name, c in result.unbalance.items()}
    out["api684"] = _api684(result)
    return out


def _api684(result: BuildResult) -> list[dict]:
    """API 684 AF and separation margin of each critical speed against the speed range
    (:func:`rotorcli.api684.assess`; `rotor campbell --operating` takes another range)."""
    from .api684 import assess, campbell_damping

    c, sr = result.campbell, result.rig.speed_range
    crit = c.critical_speeds()
    ub = result.unbalance.get("declared")
    return [a.as_json() for a in assess(crit, [campbell_damping(c, s) for s, _ in crit],
                                        sr.min, sr.max, result.response_speeds_hz,
                                        None if ub is None else ub.rms_rotor_m)]
