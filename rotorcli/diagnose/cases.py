"""Randomised diagnosis cases: rigs `rotor diagnose` was never tuned to (issue 15).

A case is a rig geometry (the thesis rig, or a generated hollow rotor on rolling bearings
with a concentric non-rotating shaft and two magnetic bearings between them, "case-study
like", with random lengths, masses, bearing and sensor positions), a *truth* that differs
from the nominal YAML by random parameter changes (support stiffness, disc masses, bearing
constants within +-20 %) and by structure (modal damping instead of Rayleigh; for the
generated rigs a mesh twice as fine), and what the diagnosis records carry: nothing, one or
two library effects with random magnitudes in a detectable range, or one effect outside
the library (rub contact in a reduced clearance, a saturating amplifier, a slowly varying
sensor gain, a narrowband disturbance, an unmodelled structural mode: a small absorber on a
bearing's shaft node, :func:`add_absorber`; a dead band in a support: its spring acts only
beyond a gap, :func:`support_peak`).

:func:`make_case` draws a case from a seed; :func:`run_case` identifies the nominal model
on a clean PRBS record of the truth, diagnoses the case's records and scores the result.
Everything is SI; records are open-loop PRBS at 2 kHz.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

LIBRARY_EFFECTS = ("external_sensor_scale", "internal_sensor_scale", "amplifier_lag",
                   "loop_delay", "bearing_eccentricity", "sensor_offset", "base_plate",
                   "cross_coupling", "support_anisotropy")
OUTSIDE_DRAWN = ("rub", "saturation", "slow_gain", "tone")
OUTSIDE_NEW = ("structural_mode", "dead_band")
OUTSIDE = OUTSIDE_DRAWN + OUTSIDE_NEW
OUTSIDE_SEED = 20_000  # the new kinds' own generator: seed + OUTSIDE_SEED
ROTATING_EFFECTS = ("unbalance", "rotor_runout", "aero_load")
ROTATING_SEED = 30_000  # the rotating cases' own generator: seed + ROTATING_SEED
# the rotating block: 3 geometries x (unbalance, run-out, aero load, unbalance + run-out)
ROTATING_GEOMETRIES = ("thesis", "case_study", "random")
ROTATING_PLAN = (("unbalance",), ("rotor_runout",), ("aero_load",),
                 ("unbalance", "rotor_runout"))
ROTATING_SEEDS = tuple(range(101, 101 + len(ROTATING_GEOMETRIES) * len(ROTATING_PLAN)))
# the first two seeds after 60 whose drawn case is a support dead band (outside_kind)
DEAD_BAND_SEEDS = (63, 78)
BALANCE_FRACTIONS = (0.3, 0.6, 0.9)  # balance speeds / the rig's default balance speed
CONFIGS = Path(__file__).resolve().parents[2] / "configs"
RATE = 2000.0
NOISE = 0.1e-6
AMPLITUDE = 0.05


# ------------------------------------------------------------------------------------------
# geometry


def generated_rig(rng: np.random.Generator, refine: int = 1, jitter: bool = True
                  ) -> dict[str, Any]:
    """A case-study-like rig as a YAML mapping: a hollow steel rotor on two rolling
    bearings, a concentric solid steel shaft pinned at both ends, two magnetic bearings
    between them and internal/external sensors; random geometry when ``jitter`` (lengths,
    disc mass and position, bearing and sensor positions); ``refine`` elements per nominal
    element (the truth's finer mesh: node k of the nominal rig is node refine (k-1) + 1)."""
    def u(lo: float, hi: float) -> float:
        return float(rng.uniform(lo, hi)) if jitter else 0.5 * (lo + hi)

    n = 8
    length = u(0.6, 0.9)
    le = length / n
    od = u(0.08, 0.1)
    mb = [int(rng.integers(2, 4)), int(rng.integers(6, 8))] if jitter else [2, 7]
    sens = [mb[0] + 1, mb[1] - 1]
    disc = int(rng.integers(4, 6)) if jitter else 5

    def R(k: int) -> str:
        return f"R{refine * (k - 1) + 1}"

    def S(k: int) -> str:
        return f"S{refine * (k - 1) + 1}"

    return {
        "name": "generated_rig", "description": "randomised case-study-like rig (issue 15)",
        "materials": {"steel": {"E": 2.1e11, "density": 7850}},
        "members": [
            {"name": "rotor", "rotating": True, "material": "steel", "node_prefix": "R",
             "damping": {"stiffness": 3.0e-5},
             "elements": [{"length": le / refine, "od": od, "id": od - 0.01,
                           "repeat": n * refine}]},
            {"name": "shaft", "material": "steel", "node_prefix": "S",
             "damping": {"stiffness": 3.0e-5},
             "elements": [{"length": le / refine, "od": u(0.025, 0.035), "repeat": n * refine}]},
        ],
        "discs": [{"name": "disc", "node": R(disc), "mass": u(1.5, 3.0), "diameter": 0.15,
                   "thickness": 0.03, "bore": od},
                  {"name": "bearing_mass_1", "node": S(mb[0]), "mass": 0.4},
                  {"name": "bearing_mass_2", "node": S(mb[1]), "mass": 0.4}],
        "supports": [{"name": "rolling_bearing_1", "node": R(1), "k": u(1.5e6, 3e6), "kr": 50,
                      "c": 60.0},
                     {"name": "rolling_bearing_2", "node": R(n + 1), "k": u(1.5e6, 3e6),
                      "kr": 50, "c": 60.0},
                     {"name": "pin_1", "node": S(1), "k": u(0.5e8, 2e8), "kr": 1e3},
                     {"name": "pin_2", "node": S(n + 1), "k": u(0.5e8, 2e8), "kr": 1e3}],
        "magnetic_bearings": [
            {"name": f"mb_{j + 1}", "rotor_node": R(mb[j]), "shaft_node": S(mb[j]),
             "axes": [f"x{j + 1}", f"y{j + 1}"], "turns": 120, "pole_area": 0.866e-4,
             "gap": 0.7e-3, "bias_current": 3.0, "current_limit": 6.0, "clearance": 0.4e-3}
            for j in range(2)],
        "sensors": {
            "internal": [{"name": f"internal_{j + 1}", "rotor_node": R(sens[j]),
                          "shaft_node": S(sens[j]), "axes": [f"x{j + 1}", f"y{j + 1}"]}
                         for j in range(2)],
            "external": [{"name": f"external_{j + 1}", "rotor_node": R(sens[j]),
                          "axes": [f"x{j + 1}", f"y{j + 1}"]} for j in range(2)]},
        "speed_range": {"min": 0, "max": 100},
        "unbalance": [],
        "analysis": {"n_modes": 8, "campbell_speeds": 10, "response_speeds": 50,
                     "sv_points": 50, "sv_max_hz": 200, "sv_speed": 0},
    }


def generated_params() -> dict[str, Any]:
    """The identification parameters of :func:`generated_rig`."""
    p = [{"name": f"kn_{a}", "kind": "bearing_kn", "axes": [a]} for a in ("x1", "y1", "x2", "y2")]
    p += [{"name": f"ki_{a}", "kind": "bearing_ki", "axes": [a]} for a in ("x1", "y1", "x2", "y2")]
    p += [{"name": "rotor_damping", "kind": "member_damping", "member": "rotor"},
          {"name": "shaft_damping", "kind": "member_damping", "member": "shaft"}]
    p += [{"name": f"{s}_{pl}", "kind": "support_lateral", "supports": [s], "planes": [pl]}
          for s in ("rolling_bearing_1", "rolling_bearing_2") for pl in ("x", "y")]
    p += [{"name": f"{s}_{pl}", "kind": "support_lateral", "supports": [s], "planes": [pl]}
          for s in ("pin_1", "pin_2") for pl in ("x", "y")]
    return {"stage_width": 0.25, "widen_factor": 2.0, "max_extra_stages": 1,
            "freeze_unidentifiable": True, "basis_max_hz": 2500,
            "frequency": {"f_min_hz": 5, "f_max_hz": 450, "segment_s": 0.25,
                          "phase_weight": 0.3},
            "stages": [{"domain": "frequency"}, {"domain": "frequency"}, {"domain": "time"},
                       {"domain": "time"}], "parameters": p}


def thesis_rig() -> dict[str, Any]:
    return yaml.safe_load((CONFIGS / "thesis_rig.yaml").read_text())


def thesis_params() -> dict[str, Any]:
    return yaml.safe_load((CONFIGS / "thesis_rig_params.yaml").read_text())


def perturbed(rig: dict[str, Any], rng: np.random.Generator, spread: float = 0.2
              ) -> dict[str, Any]:
    """A copy of ``rig`` with every support stiffness, member damping and bearing pole area
    (the bearing constant k0: kn and ki) scaled by independent factors in 1 +- ``spread``:
    the parameters an identification can reach (masses and geometry stay nominal)."""
    out = copy.deepcopy(rig)

    def f() -> float:
        return float(rng.uniform(1 - spread, 1 + spread))

    for sp in out["supports"]:
        sp["k"] = float(sp["k"]) * f()
    for m in out["members"]:
        if "damping" in m and "stiffness" in m["damping"]:
            m["damping"] = {**m["damping"], "stiffness": float(m["damping"]["stiffness"]) * f()}
    for b in out["magnetic_bearings"]:
        b["pole_area"] = float(b["pole_area"]) * f()
    return out


# ------------------------------------------------------------------------------------------
# cases


@dataclass
class Case:
    """One benchmark case: ``nominal`` rig mapping (the user's YAML), ``truth_rig`` (the
    rig the virtual rig runs: perturbed, finer, with a ``truth:`` section), ``params``
    mapping, the ``effects`` put in (library names, or one of OUTSIDE), their true
    parameters ``expect`` {effect: {param: value}}, and ``post`` record modifications."""

    seed: int
    geometry: str
    nominal: dict[str, Any]
    truth_rig: dict[str, Any]
    params: dict[str, Any]
    kind: str  # clean | single | pair | outside
    effects: list[str]
    expect: dict[str, dict[str, float]] = field(default_factory=dict)
    post: dict[str, Any] = field(default_factory=dict)


def _sign(rng: np.random.Generator) -> float:
    return float(rng.choice([-1.0, 1.0]))


def inject(name: str, truth: dict[str, Any], rig: dict[str, Any], rng: np.random.Generator
           ) -> dict[str, float]:
    """Add library effect ``name`` to ``truth`` (a ``truth:`` mapping) with a random
    magnitude in a detectable range; returns its true parameters in the diagnosis's
    names."""
    axes = [a for b in rig["magnetic_bearings"] for a in b["axes"]]
    if name in ("external_sensor_scale", "internal_sensor_scale"):
        which = name.split("_")[0]
        sc = {a: float(rng.uniform(1.2, 1.6) if rng.random() < 0.5 else rng.uniform(0.65, 0.83))
              for a in axes}
        truth.setdefault("sensors", {}).setdefault(which, {})["scale"] = sc
        return {f"scale_{a}": v for a, v in sc.items()}
    if name == "amplifier_lag":
        bw = float(rng.uniform(150.0, 500.0))
        truth.setdefault("amplifier", {})["bandwidth_hz"] = bw
        return {"bandwidth_hz": bw}
    if name == "loop_delay":
        d = float(rng.uniform(1.5e-4, 4e-4))
        truth.setdefault("amplifier", {})["delay_s"] = d
        return {"delay_s": d}
    if name == "bearing_eccentricity":
        e = {a: _sign(rng) * float(rng.uniform(4e-5, 8e-5)) for a in axes}
        truth.setdefault("bearings", {})["eccentricity"] = e
        return {f"eccentricity_{a}": v for a, v in e.items()}
    if name == "sensor_offset":
        ends = sorted({a[1:] for a in axes})
        ro = [{"end": int(e), "amplitude": float(rng.uniform(8e-6, 2e-5)),
               "phase": float(rng.uniform(-180, 180))} for e in ends]
        truth["runout"] = ro
        out = {}
        for r in ro:
            for pl in ("x", "y"):
                v = r["amplitude"] * math.cos(math.radians(r["phase"] - (0.0 if pl == "x"
                                                                           else 90.0)))
                for s in ("int", "ext"):
                    out[f"offset_{s}_{pl}{r['end']}"] = v
        return out
    if name == "base_plate":
        f = float(rng.uniform(40.0, 90.0))
        truth["base_plate"] = {"frequency_hz": f, "damping_ratio": 0.02, "mass": 60.0}
        return {"frequency_hz": f, "damping_ratio": 0.02, "mass_kg": 60.0}
    if name == "cross_coupling":
        node = max((d for d in rig["discs"] if str(d["node"]).startswith("R")),
                   key=lambda d: d["mass"])["node"]
        kxy = _sign(rng) * float(rng.uniform(0.04, 0.08)) * local_stiffness(rig, node)
        # the same sign: a stiffness cross-coupling, not a circulatory one (kxy kyx < 0 is a
        # follower force that makes the open-loop rig grow, and every record of it diverge)
        kyx = kxy * float(rng.uniform(0.3, 0.7))
        truth["cross_coupling"] = [{"node": node, "kxy": kxy, "kyx": kyx}]
        return {"kxy": kxy, "kyx": kyx}
    if name == "support_anisotropy":
        # x and y factors per non-rotating member, on all its named supports
        rotating = {m["name"] for m in rig["members"] if m.get("rotating")}
        prefix = {m.get("node_prefix", ""): m["name"] for m in rig["members"]}
        member_of = {}
        for m in rig["members"]:
            for nd in m.get("nodes", []):
                member_of[nd] = m["name"]
        scales, out = [], {}
        groups: dict[str, list[str]] = {}
        for sp in rig["supports"]:
            node = str(sp["node"])
            mem = member_of.get(node) or prefix.get(node.rstrip("0123456789"), "")
            if sp.get("name") and mem and mem not in rotating:
                groups.setdefault(mem, []).append(sp["name"])
        for mem, names in groups.items():
            fx, fy = (float(rng.uniform(0.55, 0.75)) if rng.random() < 0.5
                      else float(rng.uniform(1.35, 1.8)) for _ in range(2))
            scales += [{"support": n, "x": fx, "y": fy} for n in names]
            out[f"scale_{mem}_x"], out[f"scale_{mem}_y"] = fx, fy
        truth["supports"] = scales
        return out
    raise KeyError(name)


def local_stiffness(rig: dict[str, Any], node: str) -> float:
    """N/m: 1 / the static x compliance at ``node`` of ``rig`` (supports, couplings and the
    bearings' negative stiffness at the nominal bias): the scale of a cross-coupling there
    (a fixed N/m would be negligible on one rig and destabilise another: 2e7 N/m on the
    thesis rig's turbine, whose local stiffness is 3e5 N/m)."""
    from ..config import parse_rig
    from ..fe.assembly import assemble

    r = {k: v for k, v in rig.items() if k != "truth"}
    m = assemble(parse_rig(yaml.safe_dump(r, sort_keys=False), "<case rig>"))
    K = m.K + m.K_active - m.Bf @ np.diag(m.kn) @ m.Bf.T
    j = m.node_index[node]
    F = np.zeros(m.n_dof)
    F[j] = 1.0
    return float(1.0 / np.linalg.solve(K, F)[j])


def outside_kind(seed: int, drawn: str) -> str:
    """The out-of-library effect of outside case ``seed``: ``drawn`` (one of
    ``OUTSIDE_DRAWN``, from the case's own stream, as before the new kinds existed), or, with
    probability len(OUTSIDE_NEW) / len(OUTSIDE) from a generator of its own, one of
    ``OUTSIDE_NEW`` (each from a generator of its own): every other case, and the outside
    cases that keep their drawn kind, the same as before."""
    # one generator per new kind, each kind replacing the drawn one with probability
    # 1 / (its place in OUTSIDE): a kind added later leaves the earlier ones' cases as they
    # were (structural mode 1/5; then a support dead band 1/6 of what is left, ...)
    for j, kind in enumerate(OUTSIDE_NEW):
        orng = np.random.default_rng(seed + OUTSIDE_SEED + 10 * j)
        if orng.random() < 1.0 / (len(OUTSIDE_DRAWN) + j + 1):
            return kind
    return drawn


def add_absorber(rig: dict[str, Any], rng: np.random.Generator) -> dict[str, float]:
    """Add an unmodelled structural mode to rig mapping ``rig`` (in place): a small lightly
    damped mass-spring absorber (a bracket, a cable loom) on the shaft node of a random
    magnetic bearing: a short non-rotating member ``absorber`` (nodes ABS1, ABS2, a mass of
    half the absorber's at each) coupled to that node by a spring-damper at each end, so
    that its bounce and rocking modes both sit at ``frequency_hz`` (40-150 Hz, inside the
    records' band; 0.15-0.4 kg, damping ratio 1 % before the truth's modal damping). No
    library effect is such a mode: a base plate stands under the supports and carries the
    external sensors. Returns {node, frequency_hz, mass_kg, damping_ratio}."""
    node = str(rng.choice([b["shaft_node"] for b in rig["magnetic_bearings"]]))
    f = float(rng.uniform(40.0, 150.0))
    m = float(rng.uniform(0.15, 0.4))
    zeta = 0.01
    w = 2.0 * math.pi * f
    mat = next(iter(rig["materials"]))
    rig["members"].append({"name": "absorber", "material": mat, "node_prefix": "ABS",
                           "elements": [{"length": 0.04, "od": 0.01, "repeat": 1}]})
    rig["discs"] = list(rig["discs"]) + [{"name": f"absorber_mass_{j}", "node": f"ABS{j}",
                                          "mass": m / 2.0} for j in (1, 2)]
    # two springs of k = (m / 2) w^2 each: bounce sqrt(2k / m) = w, and rocking, with the
    # masses at the ends, k L^2 / 2 over m L^2 / 4: the same w
    rig["couplings"] = list(rig.get("couplings", [])) + [
        {"name": f"absorber_{j}", "nodes": [node, f"ABS{j}"], "k": 0.5 * m * w**2,
         "c": zeta * m * w} for j in (1, 2)]
    return {"node": node, "frequency_hz": f, "mass_kg": m, "damping_ratio": zeta}


def _draw_geometry(rng: np.random.Generator) -> str:
    return str(rng.choice(["thesis", "case_study", "random", "random"],
                          p=[0.15, 0.35, 0.25, 0.25]))


def _draw_kind(rng: np.random.Generator) -> str:
    return str(rng.choice(["clean", "single", "pair", "outside"], p=[0.2, 0.4, 0.2, 0.2]))


def draw_kind(seed: int) -> str:
    """The kind :func:`case_for` draws for ``seed`` (without building the case)."""
    if seed in ROTATING_SEEDS:
        return "single" if len(_rotating_plan(seed)[1]) == 1 else "pair"
    rng = np.random.default_rng(seed)
    _draw_geometry(rng)
    return _draw_kind(rng)


def make_case(seed: int, geometry: str | None = None, kind: str | None = None) -> Case:
    """Draw case ``seed``: geometry ('thesis', 'case_study' (the generated rig at its mid
    geometry) or 'random'), kind (clean 20 %, single 40 %, pair 20 %, outside 20 %) and
    the effects."""
    rng = np.random.default_rng(seed)
    geometry = geometry or _draw_geometry(rng)
    kind = kind or _draw_kind(rng)
    if geometry == "thesis":
        nominal, params = thesis_rig(), thesis_params()
        truth_rig = perturbed(nominal, rng)
        names = list(LIBRARY_EFFECTS)
    else:
        grng = np.random.default_rng(seed + 10_000)
        nominal = generated_rig(grng, jitter=geometry == "random")
        grng = np.random.default_rng(seed + 10_000)
        truth_rig = perturbed(generated_rig(grng, refine=2, jitter=geometry == "random"), rng)
        params = generated_params()
        names = list(LIBRARY_EFFECTS)
    truth: dict[str, Any] = {"sensors": {"internal": {"noise": NOISE},
                                         "external": {"noise": NOISE}},
                             "modal_damping": float(rng.uniform(0.004, 0.012))}
    case = Case(seed, geometry, nominal, truth_rig, params, kind, [])
    if kind == "single":
        case.effects = [str(rng.choice(names))]
    elif kind == "pair":
        pairs = [(a, b) for a in names for b in names if a < b
                 and not ({a, b} <= {"amplifier_lag", "loop_delay"})
                 and not ({a, b} <= {"bearing_eccentricity", "sensor_offset"})]
        case.effects = list(pairs[int(rng.integers(len(pairs)))])
    elif kind == "outside":
        case.effects = [outside_kind(seed, str(rng.choice(OUTSIDE_DRAWN)))]
    for name in case.effects:
        if name in LIBRARY_EFFECTS:
            case.expect[name] = inject(name, truth, truth_rig, rng)
        elif name == "rub":
            case.post["rub_fraction"] = float(rng.uniform(0.3, 0.5))
        elif name == "saturation":
            case.post["saturation_fraction"] = float(rng.uniform(0.3, 0.6))
        elif name == "slow_gain":
            case.post["slow_gain"] = (float(rng.uniform(0.15, 0.3)),
                                      float(rng.uniform(0, 2 * math.pi)))
        elif name == "tone":
            case.post["tone"] = (float(rng.uniform(2e-6, 4e-6)), float(rng.uniform(150, 350)),
                                 int(rng.integers(8)))
        elif name == "structural_mode":
            orng = np.random.default_rng(seed + OUTSIDE_SEED + 1)
            case.post["structural_mode"] = add_absorber(truth_rig, orng)
        elif name == "dead_band":
            orng = np.random.default_rng(seed + OUTSIDE_SEED + 11)
            named = [sp["name"] for sp in truth_rig["supports"] if sp.get("name")]
            case.post["dead_band"] = (str(orng.choice(named)),
                                      float(orng.uniform(0.3, 0.6)))
    truth_rig["truth"] = truth
    return case


def _rotating_plan(seed: int) -> tuple[str, tuple[str, ...]]:
    """(geometry, effects) of rotating case ``seed`` (one of ``ROTATING_SEEDS``)."""
    k = ROTATING_SEEDS.index(seed)
    return ROTATING_GEOMETRIES[k // len(ROTATING_PLAN)], ROTATING_PLAN[k % len(ROTATING_PLAN)]


def case_for(seed: int) -> Case:
    """The benchmark's case ``seed``: :func:`make_rotating_case` for ``ROTATING_SEEDS``,
    else :func:`make_case` (seeds 1..60 as they always were)."""
    return make_rotating_case(seed) if seed in ROTATING_SEEDS else make_case(seed)


def rotor_mass(rig: dict[str, Any]) -> float:
    """kg: the rotating member's translational mass (elements and discs) of rig mapping
    ``rig``: the sum of its x-DOF block of the assembled mass matrix."""
    from ..config import parse_rig
    from ..fe.assembly import assemble

    r = {k: v for k, v in rig.items() if k != "truth"}
    m = assemble(parse_rig(yaml.safe_dump(r, sort_keys=False), "<case rig>"))
    jx = [m.node_index[n] for n in m.rotor.nodes]
    return float(m.M[np.ix_(jx, jx)].sum())


def balance_speeds(rig: dict[str, Any]) -> list[float]:
    """Hz: the rotating records' speeds, ``BALANCE_FRACTIONS`` of the rig's default balance
    speed (0.85 x its first rotor mode at standstill, at most its top speed: below the
    first critical, as open-loop runs on soft supports need)."""
    from ..config import parse_rig
    from ..measure import default_balance_speed

    r = {k: v for k, v in rig.items() if k != "truth"}
    top = default_balance_speed(parse_rig(yaml.safe_dump(r, sort_keys=False), "<case rig>"))
    return [f * top for f in BALANCE_FRACTIONS]


def _truth_node(nominal: dict[str, Any], truth_rig: dict[str, Any], node: str) -> str:
    """The truth rig's name of nominal rotor node ``node`` (the generated truths have a
    finer mesh: a disc keeps its name; other nodes R k map to R refine (k - 1) + 1)."""
    for d, t in zip(nominal["discs"], truth_rig["discs"], strict=True):
        if d["node"] == node:
            return str(t["node"])
    n_nom = sum(int(e.get("repeat", 1)) for e in nominal["members"][0]["elements"])
    n_tr = sum(int(e.get("repeat", 1)) for e in truth_rig["members"][0]["elements"])
    refine = n_tr // n_nom
    k = int(node.lstrip("R"))
    return f"R{refine * (k - 1) + 1}"


def inject_rotating(name: str, truth: dict[str, Any], nominal: dict[str, Any],
                    truth_rig: dict[str, Any], speeds: list[float], rng: np.random.Generator
                    ) -> dict[str, float]:
    """Add rotating effect ``name`` to ``truth`` with a random magnitude in a detectable
    range; returns its true parameters in the diagnosis's names (nominal node names).

    unbalance: m e = eps M_rotor per balancing plane (eps 2-6 um, angle uniform), at the
    nominal's balancing planes (its declared unbalance nodes, else its two heaviest rotor
    discs: :func:`~.effects.balancing_planes`); rotor_runout: 8-20 um per end at a random
    phase; aero_load: c speed^2 at a random rotor disc, c such that the top speed's force
    over the node's local stiffness is 4-10 um, at a random angle."""
    rotor = str(nominal["members"][0].get("node_prefix", "R"))
    if name == "unbalance":
        planes = list(dict.fromkeys(str(u["node"]) for u in nominal.get("unbalance", [])))
        if not planes:
            discs = sorted((d for d in nominal["discs"] if str(d["node"]).startswith(rotor)),
                           key=lambda d: -float(d["mass"]))[:2]
            planes = [str(d["node"]) for d in discs]
        mass = rotor_mass(nominal)
        radius = 0.05
        ub, out = [], {}
        for p in planes:
            me = float(rng.uniform(2e-6, 6e-6)) * mass
            ang = float(rng.uniform(-180.0, 180.0))
            ub.append({"node": _truth_node(nominal, truth_rig, p), "mass": me / radius,
                       "radius": radius, "phase": ang})
            out[f"unbalance_{p}"], out[f"angle_{p}"] = me, ang
        truth["unbalance"] = ub
        return out
    if name == "rotor_runout":
        axes = [a for b in nominal["magnetic_bearings"] for a in b["axes"]]
        ro = [{"end": int(e), "amplitude": float(rng.uniform(8e-6, 2e-5)),
               "phase": float(rng.uniform(-180.0, 180.0))} for e in sorted({a[1:] for a in axes})]
        truth["runout"] = ro
        out = {}
        for r in ro:
            out[f"amplitude_{r['end']}"], out[f"phase_{r['end']}"] = r["amplitude"], r["phase"]
        return out
    if name == "aero_load":
        discs = [str(d["node"]) for d in nominal["discs"] if str(d["node"]).startswith(rotor)]
        node = str(rng.choice(discs))
        c = float(rng.uniform(4e-6, 1e-5)) * local_stiffness(nominal, node) / max(speeds) ** 2
        ang = float(rng.uniform(-180.0, 180.0))
        truth["aero"] = [{"node": _truth_node(nominal, truth_rig, node), "coefficient": c,
                          "angle": ang}]
        return {"coefficient": c, "angle": ang}
    raise KeyError(name)


def make_rotating_case(seed: int) -> Case:
    """Rotating case ``seed`` (one of ``ROTATING_SEEDS``): its geometry and effects from the
    fixed plan (:data:`ROTATING_PLAN` on each of :data:`ROTATING_GEOMETRIES`), everything
    else (the random geometry, the truth's perturbation and modal damping, the effects'
    magnitudes) from a generator of its own, ``seed + ROTATING_SEED``. Its records are
    balance-kind runs (:func:`rotating_records`) with the truth's unbalance the case's
    (none unless drawn)."""
    geometry, effects = _rotating_plan(seed)
    rng = np.random.default_rng(seed + ROTATING_SEED)
    if geometry == "thesis":
        nominal, params = thesis_rig(), thesis_params()
        truth_rig = perturbed(nominal, rng)
    else:
        grng = np.random.default_rng(seed + ROTATING_SEED + 10_000)
        nominal = generated_rig(grng, jitter=geometry == "random")
        grng = np.random.default_rng(seed + ROTATING_SEED + 10_000)
        truth_rig = perturbed(generated_rig(grng, refine=2, jitter=geometry == "random"), rng)
        params = generated_params()
    truth: dict[str, Any] = {"sensors": {"internal": {"noise": NOISE},
                                         "external": {"noise": NOISE}},
                             "modal_damping": float(rng.uniform(0.004, 0.012)),
                             "unbalance": []}
    speeds = balance_speeds(nominal)
    case = Case(seed, geometry, nominal, truth_rig, params,
                "single" if len(effects) == 1 else "pair", list(effects),
                post={"rotating": speeds})
    for name in effects:
        case.expect[name] = inject_rotating(name, truth, nominal, truth_rig, speeds, rng)
    truth_rig["truth"] = truth
    return case


# ------------------------------------------------------------------------------------------
# records


def _measure(rig_map: dict[str, Any], bias: float, seed: int, duration: float,
             amplitude: float = AMPLITUDE):
    from ..config import parse_rig
    from ..measure import MeasureOptions, measure
    from ..sim.truth import parse_truth

    rig = parse_rig(yaml.safe_dump(rig_map, sort_keys=False), "<case truth>")
    return measure(rig, parse_truth(rig), MeasureOptions(
        test="prbs", duration_s=duration, sample_rate_hz=RATE, seed=seed,
        bias_current_a=bias, amplitude_a=amplitude))


def rotating_records(case: Case, duration: float = 1.0) -> list:
    """Balance-kind runs (open loop, 3 A bias, no input) of ``case``'s truth at the speeds
    ``case.post['rotating']``, each ``duration`` s at 2 kHz after 1 s of settling."""
    from ..config import parse_rig
    from ..measure import MeasureOptions, measure
    from ..sim.truth import parse_truth

    rig = parse_rig(yaml.safe_dump(case.truth_rig, sort_keys=False), "<case truth>")
    truth = parse_truth(rig)
    return [measure(rig, truth, MeasureOptions(
        test="balance", speed_hz=sp, duration_s=duration, settle_s=1.0, sample_rate_hz=RATE,
        seed=case.seed * 7 + k, bias_current_a=3.0))
        for k, sp in enumerate(case.post["rotating"])]


def case_records(case: Case, duration: float = 1.0) -> list:
    """The diagnosis records of ``case`` (a rotating case's: :func:`rotating_records`): PRBS
    at 3 A and 2 A bias with its effects, the outside-library ones applied to the rig (rub:
    clearance at a fraction of the clean record's peak bearing displacement; saturation:
    current limit of the 3 A record's coils a fraction of the test amplitude above the
    bias) or to the readings (slow gain: a gain 1 + a sin(pi t / T + phi) on every
    channel; tone: a sine on one channel)."""
    if "rotating" in case.post:
        return rotating_records(case, duration)
    out = []
    for k, bias in enumerate((3.0, 2.0)):
        rig_map = copy.deepcopy(case.truth_rig)
        if "rub_fraction" in case.post:
            clean = _measure(rig_map, bias, case.seed * 7 + k, duration)
            peak = float(np.abs(clean.internal).max())
            for b in rig_map["magnetic_bearings"]:
                b["clearance"] = max(case.post["rub_fraction"] * peak, 1e-5)
        if "dead_band" in case.post:
            name, frac = case.post["dead_band"]
            clean = _measure(rig_map, bias, case.seed * 7 + k, duration)
            peak = support_peak(rig_map, clean, name)
            rig_map["truth"] = {**rig_map["truth"], "support_clearance": [
                {"support": name, "gap": max(frac * peak, 1e-8), "planes": ["x", "y"]}]}
        if "saturation_fraction" in case.post and k == 0:
            for b in rig_map["magnetic_bearings"]:
                b["current_limit"] = bias + case.post["saturation_fraction"] * AMPLITUDE
        rec = _measure(rig_map, bias, case.seed * 7 + k, duration)
        if "slow_gain" in case.post:
            a, ph = case.post["slow_gain"]
            g = 1.0 + a * np.sin(np.pi * rec.time / rec.time[-1] + ph + k)
            rec.internal = rec.internal * g[:, None]
            if rec.external is not None:
                rec.external = rec.external * g[:, None]
        if "tone" in case.post:
            amp, f, ch = case.post["tone"]
            y = rec.internal if ch < 4 or rec.external is None else rec.external
            y[:, ch % 4] += amp * np.sin(2 * np.pi * f * rec.time + 0.3 * k)
        out.append(rec)
    return out


def support_peak(rig_map: dict[str, Any], rec, support: str) -> float:
    """m: the peak lateral displacement (either plane) of support ``support``'s node in
    record ``rec`` of the truth ``rig_map``, from the linear truth's frequency response to
    the record's coil currents, H(w) = (K - Bf diag(kn) Bf^T - w^2 M + i w C)^-1 Bf
    diag(ki) at the record's bias (the supports closed, the bearings linearised): the
    scale of a dead band's gap. Records carry only the sensors, not the support's motion."""
    from ..config import parse_rig
    from ..reduce import bearing_gains
    from ..sim.truth import parse_truth, virtual_rig

    rig = parse_rig(yaml.safe_dump(rig_map, sort_keys=False), "<case truth>")
    vr = virtual_rig(rig, parse_truth(rig))
    m = vr.model
    kn, ki = bearing_gains(m.kn, m.ki, m.bias_current, m.bearing_constant, m.gap,
                           rec.bias_current_a)
    K = vr.K + m.K_active - m.Bf @ np.diag(kn) @ m.Bf.T
    C = m.C + m.C_active
    node = next(sp.node for sp in rig.supports if sp.name == support)
    j = m.node_index[node]
    cur = np.asarray(rec.current, float)
    cur = cur - cur.mean(axis=0)
    n, fs = len(cur), rec.sample_rate_hz
    Ic = np.fft.rfft(cur, axis=0)
    w = 2 * np.pi * np.fft.rfftfreq(n, 1.0 / fs)
    F = m.Bf @ np.diag(ki)
    U = np.zeros((len(w), 2), complex)
    for k in range(1, len(w)):
        X = np.linalg.solve(K - w[k] ** 2 * m.M + 1j * w[k] * C, F @ Ic[k])
        U[k] = X[j], X[j + 1]
    u = np.fft.irfft(U, n=n, axis=0)
    return float(np.abs(u).max())


def identified(case: Case, duration: float = 1.0):
    """(model, rig, rig text): the nominal model identified on a clean 3 A PRBS record of the
    case's truth (its effects removed, its structural differences kept)."""
    from ..config import parse_rig
    from ..fe.assembly import assemble
    from ..identify import identified_model, identify, param_system
    from ..identify.params import parse_params

    text = yaml.safe_dump(case.nominal, sort_keys=False)
    rig = parse_rig(text, "<case nominal>")
    model = assemble(rig)
    clean = copy.deepcopy(case.truth_rig)
    clean["truth"] = {k: v for k, v in clean["truth"].items()
                      if k in ("sensors", "modal_damping")}
    clean["truth"]["sensors"] = {"internal": {"noise": NOISE}, "external": {"noise": NOISE}}
    rec = _measure(clean, 3.0, case.seed * 7 + 5, duration)
    params = parse_params(yaml.safe_dump(case.params, sort_keys=False), "<case params>")
    ident = identify(model, rig, params, [("clean_prbs", rec)], require_convergence=False)
    return identified_model(model, param_system(model, rig, params), ident.theta), rig, text


# ------------------------------------------------------------------------------------------
# scoring


# (amount, angle) parameter pairs of the rotating effects, scored as one complex vector
VECTOR_PARAMS = {"unbalance": ("unbalance_", "angle_"), "rotor_runout": ("amplitude_", "phase_"),
                 "aero_load": ("coefficient", "angle")}


def vector_errors(name: str, exp: dict[str, float], got: dict[str, float]
                  ) -> list[dict[str, float]]:
    """The (amount, angle) pairs of rotating effect ``name`` (``VECTOR_PARAMS``): per pair
    {amount: relative error of the amount, angle_deg: the angle's error in degrees (wrapped
    to +-180), vector: |a e^{j phi} - a0 e^{j phi0}| / a0}; missing fitted values skip a pair."""
    amt, ang = VECTOR_PARAMS[name]
    out = []
    for k, a0 in exp.items():
        if not k.startswith(amt):
            continue
        ka = ang + k[len(amt):]
        if ka not in exp or k not in got or ka not in got or a0 == 0:
            continue
        z0 = a0 * np.exp(1j * math.radians(exp[ka]))
        z = got[k] * np.exp(1j * math.radians(got[ka]))
        out.append({"amount": abs(got[k] - a0) / abs(a0),
                    "angle_deg": float((got[ka] - exp[ka] + 180.0) % 360.0 - 180.0),
                    "vector": float(abs(z - z0) / abs(a0))})
    return out


def param_errors(case: Case, chosen: list[dict[str, Any]]) -> dict[str, float]:
    """{effect: median relative error of its fitted parameters against the truth} for the
    chosen effects that are in the case (damping ratio and mass of a plate are not scored:
    the plate's mode is what the records see; a rotating effect's amount and angle are
    scored together, as the relative error of the vector: :func:`vector_errors`)."""
    out = {}
    for c in chosen:
        exp = case.expect.get(c["name"])
        if not exp:
            continue
        got_all = {k: v.get("value") for k, v in c["params"].items()}
        if c["name"] in VECTOR_PARAMS:
            errs = [v["vector"] for v in vector_errors(c["name"], exp, got_all)]
            if errs:
                out[c["name"]] = float(np.median(errs))
            continue
        errs = []
        for k, v in exp.items():
            if c["name"] == "base_plate" and k != "frequency_hz":
                continue
            got = got_all.get(k)
            if got is not None and v != 0:
                errs.append(abs(got - v) / abs(v))
        if errs:
            out[c["name"]] = float(np.median(errs))
    return out


def param_detail(case: Case, chosen: list[dict[str, Any]]) -> dict[str, list]:
    """{rotating effect: :func:`vector_errors`} for the chosen rotating effects of the case."""
    out = {}
    for c in chosen:
        if c["name"] in VECTOR_PARAMS and c["name"] in case.expect:
            out[c["name"]] = vector_errors(c["name"], case.expect[c["name"]],
                                           {k: v.get("value") for k, v in c["params"].items()})
    return out


def run_case(case: Case, duration: float = 1.0, ident_duration: float = 1.0
             ) -> dict[str, Any]:
    """Identify, measure, diagnose, score: {seed, geometry, kind, truth (effects), chosen,
    top1, unexplained, error_before, error_after, param_error, seconds}."""
    from ..diagnose.stage import run, summary

    t0 = time.perf_counter()
    # the thesis rig's parameters file asks for 0.5 s FRF segments: more than 4 of them
    model, rig, text = identified(case, max(ident_duration,
                                            2.0 if case.geometry == "thesis" else 0.0))
    t1 = time.perf_counter()
    recs = case_records(case, duration)
    d = run(model, recs, rig_text=text)
    s = summary(d)
    return {"seed": case.seed, "geometry": case.geometry, "kind": case.kind,
            "truth": case.effects, "chosen": s["chosen"],
            "top1": s["chosen"][0] if s["chosen"] else None,
            "unexplained": len(s["unexplained"]),
            "findings": [u.get("signature", "") for u in s["unexplained"]],
            "mode_findings": [u.get("signature", "") for u in s["mode_findings"]],
            "next_tests": s["next_tests"],
            "error_before": s["error_before"], "error_after": s["error_after"],
            "param_error": param_errors(case, d.chosen),
            "param_detail": param_detail(case, d.chosen),
            "rotating": "rotating" in case.post,
            "rejected": {c["name"]: c.get("rejected_because", [])
                         for c in s["candidates"][:4]},
            "rounds": [{"accepted": rd.accepted,
                        "top": [{"name": c["name"], "delta_bic": c["delta_bic"],
                                 "explained": c["explained"],
                                 "held_out_z": (c["held_out"] or {}).get("z"),
                                 "ambiguous_with": c.get("ambiguous_with"),
                                 "whittle_over_accepted": c.get("whittle_over_accepted"),
                                 "rejected": c["rejected_because"]}
                                for c in rd.candidates[:5] + [c for c in rd.candidates[5:]
                                                              if c.get("pair")]]}
                       for rd in d.rounds],
            "seconds_identify": t1 - t0, "seconds": time.perf_counter() - t0}
