"""Side-by-side timing of Campbell and unbalance response against ROSS 2.3 (issue 21).

Run: `.venv/bin/python benchmarks/perf_ross.py` in a venv where ROSS is installed (the
``bench`` extra); without ROSS only our times are printed. With ROSS in a venv of its own
(the same numpy / scipy), put this checkout and PyYAML on its path:
`PYTHONPATH=<dir with yaml>:. <ross venv>/bin/python benchmarks/perf_ross.py`.
PERF_ROSS_RUNS sets the runs per timing (default 3); BLAS runs single-threaded unless
OPENBLAS_NUM_THREADS / OMP_NUM_THREADS are set.

The model is the case-study rotor of thesis Chapter 3 (configs/case_study.yaml): the hollow
steel rotor (20 Euler-Bernoulli elements, OD 0.3 m, ID 0.25 m), discs D1-D3 and its two
1e9 N/m bearings. In the case study the secondary shaft is pinned to ground and the
mid-span coupling is inactive, so the rotor and the shaft are uncoupled systems; ROSS's
co-axial rotor would spin the shaft too, so the like-for-like comparison is the rotor
alone, built on both sides from the same numbers: in ROSS as ShaftElement (no shear, no
rotary inertia, gyroscopic on: our element, thesis Appendix A), DiskElement (mass, Id, Ip
from the same annular-disc formulas) and BearingElement (kxx = kyy = 1e9 N/m, no damping).
Before timing, the first three natural frequencies at 0 rpm must agree within 1 %.

Timed (seconds per run, each the call alone): our :func:`rotorcli.fe.modal.campbell` over
50 speeds and :func:`rotorcli.fe.response.unbalance_response` over 1000 frequencies,
against ROSS's ``Rotor.run_campbell`` and ``Rotor.run_unbalance_response`` over the same
speeds (rad/s). Import time is excluded on both sides, and so is model construction (our
``assemble``, ROSS's ``Rotor(...)``): each ROSS run gets a freshly built rotor, because
ROSS caches ``run_modal`` and ``run_freq_response`` per rotor. Our times for the whole
case-study system (rotor and shaft, 176 DOFs) are reported too. Scaling: the rotor's mesh
refined x1, x2, x4, x8, with fewer speeds and frequencies (ROSS keeps the full transfer
matrix at every frequency: 1000 frequencies at x8 would need ~45 GB).
"""

from __future__ import annotations

import os
import sys
import time
import warnings
from pathlib import Path

# one BLAS thread on both sides unless the caller chose (before numpy is first imported):
# on a shared 2-core machine threaded BLAS calls fight and times scatter by 10x
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import yaml  # noqa: E402

from rotorcli.config import Rig, parse_rig  # noqa: E402
from rotorcli.fe.assembly import assemble  # noqa: E402
from rotorcli.fe.modal import campbell, coupled_modes  # noqa: E402
from rotorcli.fe.response import unbalance_response  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "case_study.yaml"
N_SPEEDS = 50
N_FREQS = 1000
N_MODES = 12  # ours (the config's n_modes); ROSS run_campbell keeps its default, 6
SCALE = (1, 2, 4, 8)
SCALE_SPEEDS = 5
SCALE_FREQS = 10
TWO_PI = 2.0 * np.pi


def available() -> tuple[bool, str]:
    """(ROSS importable?, the reason when it is not)."""
    try:
        import ross  # noqa: F401
    except Exception as exc:  # ImportError, or a broken dependency of ROSS
        return False, f"ROSS not importable: {type(exc).__name__}: {exc}"
    return True, ""


def _rotor_rig(refine: int = 1, whole: bool = False) -> Rig:
    """The case-study rig, its members' elements split ``refine`` times (node names and the
    nodes of discs, supports and unbalance renumbered to the same positions); ``whole``:
    rotor and secondary shaft, else the rotor alone with its discs and bearings."""
    data = yaml.safe_load(CONFIG.read_text())
    members = data["members"] if whole else data["members"][:1]
    prefixes = {m["node_prefix"]: m for m in members}
    for m in members:
        for e in m["elements"]:
            e["length"] = e["length"] / refine
            e["repeat"] = e["repeat"] * refine

    def renode(node: str) -> str | None:
        p, i = node[0], int(node[1:])
        return f"{p}{(i - 1) * refine + 1}" if p in prefixes else None

    data["members"] = members
    for key in ("discs", "supports", "unbalance"):
        kept = []
        for item in data.get(key, []):
            node = renode(item["node"])
            if node is not None:
                kept.append({**item, "node": node})
        data[key] = kept
    cpl = [c for c in data.get("couplings", []) if all(renode(n) for n in c["nodes"])]
    data["couplings"] = [{**c, "nodes": [renode(n) for n in c["nodes"]]} for c in cpl]
    return parse_rig(yaml.safe_dump(data), str(CONFIG))


def _ross_rotor(rig: Rig):
    """The rotor member of ``rig`` as a ROSS Rotor with the same elements, discs and
    bearings (SI; ROSS nodes count from 0 where ours from 1)."""
    import ross as rs

    m = rig.members[0]
    mat = rig.materials[m.material]
    steel = rs.Material(name="rig_steel", rho=mat.density, E=mat.E, Poisson=0.3)
    shaft = []
    for e in m.elements:
        for _ in range(e.repeat):
            shaft.append(rs.ShaftElement(L=e.length, idl=e.id, odl=e.od, material=steel,
                                         shear_effects=False, rotary_inertia=False,
                                         gyroscopic=True))
    prefix = m.node_prefix
    disks = []
    for d in rig.discs:
        if d.node.startswith(prefix):
            Id, Ip = d.inertias()
            disks.append(rs.DiskElement(n=int(d.node[len(prefix):]) - 1, m=d.mass, Id=Id,
                                        Ip=Ip))
    bearings = []
    for s in rig.supports:
        if s.node.startswith(prefix):
            (kxx, _), (_, kyy) = s.lateral()[0]
            (cxx, _), (_, cyy) = s.lateral()[1]
            bearings.append(rs.BearingElement(n=int(s.node[len(prefix):]) - 1, kxx=kxx,
                                              kyy=kyy, cxx=cxx, cyy=cyy))
    return rs.Rotor(shaft, disks, bearings)


def _distinct(f: np.ndarray, k: int = 3, rtol: float = 1e-4) -> list[float]:
    """The first ``k`` distinct values of ascending ``f`` (x-y pairs counted once), Hz."""
    out: list[float] = []
    for v in np.sort(f):
        if v > 0.1 and (not out or v > out[-1] * (1 + rtol)):
            out.append(float(v))
    return out[:k]


def frequencies(rig: Rig) -> dict:
    """First three natural frequencies at 0 rpm, Hz, ours and ROSS's, and their largest
    relative difference."""
    ours = _distinct(coupled_modes(assemble(rig), 0.0, N_MODES).frequency_hz)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        modal = _ross_rotor(rig).run_modal(speed=0.0, num_modes=2 * N_MODES, sparse=False)
    # ROSS's 6 DOFs per node include axial and torsional motion: lateral modes only
    lateral = [i for i in range(len(modal.wn)) if _lateral(modal, i)]
    ross = _distinct(np.asarray(modal.wn)[lateral] / TWO_PI)
    rel = max(abs(a / b - 1) for a, b in zip(ours, ross, strict=True))
    return {"rotor": ours, "ross": ross, "max_rel_diff": float(rel)}


def _lateral(modal, i: int) -> bool:
    """Mode ``i`` of a ROSS ModalResults is lateral: bending DOFs (x, y and their slopes,
    ROSS's DOFs 0, 1, 3, 4 of [x, y, z, alpha, beta, theta] per node) dominate its shape."""
    v = np.abs(modal.evectors[: modal.ndof, i])
    dof = np.arange(modal.ndof) % modal.number_dof
    bending = np.isin(dof, (0, 1, 3, 4))
    return float(np.sum(v[bending] ** 2)) > 0.5 * float(np.sum(v ** 2))


def _ours_campbell(model, speeds_hz):
    return lambda: campbell(model, speeds_hz, N_MODES)


def _ours_unbalance(rig: Rig, model, freqs_hz):
    ub = [(u.node, u.mass * u.radius, u.phase) for u in rig.unbalance]
    return lambda: unbalance_response(model, freqs_hz, ub)


def _time(make, runs: int) -> list[float]:
    """Seconds of ``make()()`` per run: ``make`` builds (untimed), its result is timed."""
    out = []
    for _ in range(runs):
        fn = make()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # ROSS: singular K at 0 rad/s (free axial DOFs)
            t = time.perf_counter()
            fn()
            out.append(time.perf_counter() - t)
    return out


def _ross_campbell(rig: Rig, speeds_hz):
    def make():
        rotor = _ross_rotor(rig)
        return lambda: rotor.run_campbell(TWO_PI * speeds_hz)
    return make


def _ross_unbalance(rig: Rig, freqs_hz):
    u = rig.unbalance[0]
    node = int(u.node[len(rig.members[0].node_prefix):]) - 1

    def make():
        rotor = _ross_rotor(rig)
        return lambda: rotor.run_unbalance_response(node, u.mass * u.radius,
                                                    np.deg2rad(u.phase),
                                                    frequency=TWO_PI * freqs_hz)
    return make


def _ours(rig: Rig, n_speeds: int, n_freqs: int, runs: int) -> tuple[list, list]:
    model = assemble(rig, sparse=4 * len(rig.node_member()) > _dense_max())
    sr = rig.speed_range
    speeds = np.linspace(sr.min, sr.max, n_speeds)
    freqs = np.linspace(sr.min, sr.max, n_freqs)
    return (_time(lambda: _ours_campbell(model, speeds), runs),
            _time(lambda: _ours_unbalance(rig, model, freqs), runs))


def _dense_max() -> int:
    from rotorcli.fe.sparse import DENSE_MAX_DOF
    return DENSE_MAX_DOF


def compare(runs: int = 3) -> dict:
    """Frequencies and timings, ours against ROSS's (ROSS's entries None without ROSS).

    Returns {"frequencies_hz": {"rotor", "ross", "max_rel_diff"}, "campbell": {"speeds",
    "rotor_s", "ross_s"}, "unbalance": {"frequencies", "rotor_s", "ross_s"}, "scaling":
    {"nodes", "rotor_s", "ross_s", ...}}; times in seconds per run. "whole_system" holds our
    times on the rotor-and-shaft case study. Raises RuntimeError when the two models'
    first three frequencies differ by more than 1 %."""
    have, _ = available()
    rig = _rotor_rig()
    sr = rig.speed_range
    speeds = np.linspace(sr.min, sr.max, N_SPEEDS)
    freqs = np.linspace(sr.min, sr.max, N_FREQS)
    out: dict = {}
    if have:
        out["frequencies_hz"] = frequencies(rig)
        if out["frequencies_hz"]["max_rel_diff"] > 0.01:
            raise RuntimeError(f"ROSS and rotor models differ: {out['frequencies_hz']}")
    else:
        out["frequencies_hz"] = {"rotor": _distinct(coupled_modes(assemble(rig), 0.0,
                                                                  N_MODES).frequency_hz),
                                 "ross": None, "max_rel_diff": None}
    camp, unb = _ours(rig, N_SPEEDS, N_FREQS, runs)
    out["campbell"] = {"speeds": N_SPEEDS, "rotor_s": camp,
                       "ross_s": _time(_ross_campbell(rig, speeds), runs) if have else None}
    out["unbalance"] = {"frequencies": N_FREQS, "rotor_s": unb,
                        "ross_s": _time(_ross_unbalance(rig, freqs), runs) if have else None}
    wc, wu = _ours(_rotor_rig(whole=True), N_SPEEDS, N_FREQS, runs)
    out["whole_system"] = {"dofs": 4 * len(_rotor_rig(whole=True).node_member()),
                           "campbell_s": wc, "unbalance_s": wu}
    out["scaling"] = _scaling(runs, have)
    return out


def _scaling(runs: int, have: bool) -> dict:
    """Campbell (SCALE_SPEEDS speeds) plus unbalance response (SCALE_FREQS frequencies) of
    the rotor refined x1 ... x8: best-of-``runs`` seconds of each, summed."""
    res: dict = {"nodes": [], "rotor_s": [], "ross_s": [] if have else None,
                 "speeds": SCALE_SPEEDS, "frequencies": SCALE_FREQS,
                 "rotor_campbell_s": [], "rotor_unbalance_s": [],
                 "ross_campbell_s": [] if have else None,
                 "ross_unbalance_s": [] if have else None}
    for r in SCALE:
        rig = _rotor_rig(r)
        sr = rig.speed_range
        speeds = np.linspace(sr.min, sr.max, SCALE_SPEEDS)
        freqs = np.linspace(sr.min, sr.max, SCALE_FREQS)
        res["nodes"].append(len(rig.node_member()))
        c, u = _ours(rig, SCALE_SPEEDS, SCALE_FREQS, runs)
        res["rotor_campbell_s"].append(min(c))
        res["rotor_unbalance_s"].append(min(u))
        res["rotor_s"].append(min(c) + min(u))
        if have:
            c = min(_time(_ross_campbell(rig, speeds), runs))
            u = min(_time(_ross_unbalance(rig, freqs), runs))
            res["ross_campbell_s"].append(c)
            res["ross_unbalance_s"].append(u)
            res["ross_s"].append(c + u)
    return res


def _fmt(ts) -> str:
    return "n/a" if ts is None else f"{min(ts):.4f} s (min of {len(ts)})"


def main() -> None:
    have, why = available()
    load0 = os.getloadavg()[0]
    res = compare(int(os.environ.get("PERF_ROSS_RUNS", "3")))
    f = res["frequencies_hz"]
    print(f"load (1-min average) {load0:.2f} before, {os.getloadavg()[0]:.2f} after; "
          f"{os.cpu_count()} CPUs; BLAS threads {os.environ.get('OPENBLAS_NUM_THREADS')}")
    if not have:
        print(why)
    print(f"first three frequencies, Hz: ours {np.round(f['rotor'], 3).tolist()}  "
          f"ROSS {None if f['ross'] is None else np.round(f['ross'], 3).tolist()}  "
          f"max rel diff {f['max_rel_diff']}")
    for key, n in (("campbell", "speeds"), ("unbalance", "frequencies")):
        r = res[key]
        line = f"{key:9s} {r[n]:5d} {n:11s}: ours {_fmt(r['rotor_s'])}  ROSS {_fmt(r['ross_s'])}"
        if r["ross_s"] is not None:
            line += f"  ratio {min(r['ross_s']) / min(r['rotor_s']):.1f}x"
        print(line)
    w = res["whole_system"]
    print(f"whole case study ({w['dofs']} DOFs, ours): campbell {_fmt(w['campbell_s'])}, "
          f"unbalance {_fmt(w['unbalance_s'])}")
    s = res["scaling"]
    print(f"scaling ({s['speeds']} speeds + {s['frequencies']} frequencies), s:")
    for i, n in enumerate(s["nodes"]):
        ross = "n/a" if s["ross_s"] is None else (f"{s['ross_s'][i]:.4f} "
                                                   f"({s['ross_campbell_s'][i]:.4f} + "
                                                   f"{s['ross_unbalance_s'][i]:.4f})")
        print(f"  nodes {n:4d}: ours {s['rotor_s'][i]:.4f} ({s['rotor_campbell_s'][i]:.4f} + "
              f"{s['rotor_unbalance_s'][i]:.4f})  ROSS {ross}")


if __name__ == "__main__":
    sys.exit(main())
