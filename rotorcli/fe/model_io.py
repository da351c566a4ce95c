"""Write an assembled :class:`~rotorcli.fe.assembly.Model` to HDF5 and read it back.

Layout under the model artifact's root:
``/matrices/{M,K,C,G,K_active,C_active,K_inactive,C_inactive,Bf,C_internal,C_external}``,
``/dofs/labels``, ``/members/<name>/{nodes,z,first_dof}`` (+ attr ``rotating``),
``/bearings/{axes,kn,ki,bias_current,bearing_constant,gap,current_limit,clearance}``,
``/sensors/external_axes``, ``/rig_unbalance/{node,me,phase_deg}`` (the rig's declared unbalance
set: rotor node, m e kg m, phase deg; absent in artifacts written before it was stored).

A sparse model's (n, n) matrices (and B_unbalance) are stored as CSR groups instead of dense
datasets: ``/matrices/<name>/{data,indices,indptr}`` with attributes ``layout = "csr"``,
``shape`` and ``units``; :func:`load_model` reads either layout back as dense arrays (or as
CSR with ``sparse=True``).
"""

from __future__ import annotations

import h5py
import numpy as np
import scipy.sparse as sp

from ..artifacts import Artifact, write_array
from ..errors import InputError
from ..limits import ANGLE, MAX_UNBALANCE
from .assembly import MemberInfo, Model

MATRIX_UNITS = {
    "M": "kg", "K": "N/m", "C": "N s/m", "G": "kg m^2 (x Omega -> N s/m)",
    "K_active": "N/m", "C_active": "N s/m", "K_inactive": "N/m", "C_inactive": "N s/m",
    "Bf": "1", "C_internal": "1", "C_external": "1",
}
BEARING_UNITS = {"kn": "N/m", "ki": "N/A", "bias_current": "A", "bearing_constant": "N m^2/A^2",
                 "gap": "m", "current_limit": "A", "clearance": "m"}


def _write_matrix(g: h5py.Group, name: str, A, units: str, **attrs) -> None:
    if not sp.issparse(A):
        write_array(g, name, A, units, **attrs)
        return
    A = sp.csr_array(A)
    h = g.create_group(name)
    h.attrs.update({"layout": "csr", "shape": A.shape, "units": units, **attrs})
    write_array(h, "data", A.data, units)
    write_array(h, "indices", A.indices, "1")
    write_array(h, "indptr", A.indptr, "1")


def _read_matrix(art: Artifact, name: str, shape: tuple[int | None, ...], sparse: bool):
    """Dataset or CSR group ``name``, checked against ``shape``."""
    node = art.f.get(name)
    if not isinstance(node, h5py.Group):
        A = art.array(name, shape)
        return sp.csr_array(A) if sparse else A
    shp = tuple(int(v) for v in node.attrs.get("shape", ()))
    if node.attrs.get("layout") != "csr" or len(shp) != len(shape) or any(
            s is not None and s != a for s, a in zip(shape, shp, strict=True)):
        raise InputError(f"group /{name} is not a CSR matrix of shape {shape}", file=art.path)
    try:
        A = sp.csr_array((art.array(f"{name}/data"), art.array(f"{name}/indices"),
                          art.array(f"{name}/indptr")), shape=shp)
        A.check_format(full_check=True)
    except ValueError as exc:
        raise InputError(f"group /{name} is not a valid CSR matrix ({exc})",
                         file=art.path) from None
    return A if sparse else A.toarray()


def _b_unbalance(model: Model):
    if not model.is_sparse:
        return model.B_unbalance
    r = model.rotor
    k = np.arange(len(r.nodes))
    rows = np.concatenate([r.first_dof + 4 * k, r.first_dof + 4 * k + 1])
    cols = np.concatenate([2 * k, 2 * k + 1])
    return sp.csr_array((np.ones(len(rows)), (rows, cols)), shape=(model.n_dof, 2 * len(k)))


def save_model(f: h5py.Group, model: Model) -> None:
    g = f.create_group("matrices")
    for name, units in MATRIX_UNITS.items():
        _write_matrix(g, name, getattr(model, name), units)
    write_array(f.require_group("dofs"), "labels", np.array(model.dof_labels, dtype=object), "1")
    mg = f.create_group("members")
    for i, m in enumerate(model.members):
        gm = mg.create_group(m.name)
        gm.attrs["rotating"] = m.rotating
        gm.attrs["order"] = i
        write_array(gm, "nodes", np.array(m.nodes, dtype=object), "1")
        write_array(gm, "z", m.z, "m")
        gm.attrs["first_dof"] = m.first_dof
    b = f.create_group("bearings")
    write_array(b, "axes", np.array(model.axes, dtype=object), "1")
    for name, units in BEARING_UNITS.items():
        write_array(b, name, getattr(model, name), units)
    b.attrs["amplifier_bandwidth_hz"] = (np.nan if model.amplifier_bandwidth_hz is None
                                         else float(model.amplifier_bandwidth_hz))
    b.attrs["loop_delay_s"] = float(model.loop_delay_s)
    _write_matrix(g, "B_unbalance", _b_unbalance(model), "1",
                  note="columns: Fx, Fy at each rotor node in order")
    write_array(f.require_group("sensors"), "external_axes",
                np.array(model.external_axes, dtype=object), "1")
    if model.unbalance is not None:
        _write_unbalance(f.create_group("rig_unbalance"), model.unbalance)
    f.attrs["model_name"] = model.name


def _write_unbalance(g: h5py.Group, unbalance) -> None:
    g.attrs["note"] = ("the rig config's declared unbalance set, one entry per row: rotor "
                       "node, m e (mass x radius), phase from the x axis")
    write_array(g, "node", np.array([u[0] for u in unbalance], dtype=object), "1")
    write_array(g, "me", np.array([u[1] for u in unbalance], float), "kg m")
    write_array(g, "phase_deg", np.array([u[2] for u in unbalance], float), "deg")


def _read_unbalance(art: Artifact, rotor_nodes: list[str]
                    ) -> tuple[tuple[str, float, float], ...] | None:
    """The stored ``/rig_unbalance`` set, checked as the config schema checks it (a rotor
    node, 0 < m e <= MAX_UNBALANCE kg m, a phase within ANGLE); None if not stored."""
    if "rig_unbalance" not in art.f:
        return None
    nodes = [str(x) for x in art.array("rig_unbalance/node", (None,), kind="text")]
    k = len(nodes)
    me = art.array("rig_unbalance/me", (k,))
    phase = art.array("rig_unbalance/phase_deg", (k,), kind="real")
    for i, (nd, v, ph) in enumerate(zip(nodes, me, phase, strict=True)):
        if nd not in rotor_nodes:
            raise InputError(f"dataset /rig_unbalance/node row {i} is {nd!r}, not a rotor node"
                             f"; allowed: {', '.join(rotor_nodes)}", file=art.path,
                             field="/rig_unbalance/node")
        if not 0 < v <= MAX_UNBALANCE:
            raise InputError(f"dataset /rig_unbalance/me row {i} is {v:g} kg m; allowed: > 0 "
                             f"and up to {MAX_UNBALANCE:g} kg m", file=art.path,
                             field="/rig_unbalance/me")
        if not ANGLE.contains(float(ph)):
            raise InputError(f"dataset /rig_unbalance/phase_deg row {i} is {ph:g} deg; allowed: "
                             f"{ANGLE}", file=art.path, field="/rig_unbalance/phase_deg")
    return tuple((nd, float(v), float(ph)) for nd, v, ph in zip(nodes, me, phase, strict=True))


def load_model(art: Artifact, sparse: bool = False) -> Model:
    """Rebuild the model stored in an open artifact, checking the shapes agree. Its (n, n)
    matrices are dense arrays, or CSR arrays with ``sparse=True``, whichever way stored."""
    f = art.f
    if "matrices" not in f or "members" not in f:
        raise InputError("group /matrices or /members is missing: not a model", file=art.path)
    if "matrices/M" not in f:
        raise InputError("dataset /matrices/M is missing", file=art.path)
    M = _read_matrix(art, "matrices/M", (None, None), sparse)
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise InputError(f"dataset /matrices/M has shape {M.shape}, expected square",
                         file=art.path)
    n = M.shape[0]
    mats = {k: _read_matrix(art, f"matrices/{k}", (n, n), sparse) for k in
            ("K", "C", "G", "K_active", "C_active", "K_inactive", "C_inactive")}
    axes = [str(a) for a in art.array("bearings/axes")] if "bearings/axes" in f else []
    a = len(axes)
    Bf = art.array("matrices/Bf", (n, a))
    C_int = art.array("matrices/C_internal", (None, n))
    C_ext = art.array("matrices/C_external", (None, n))
    bearing = {k: art.array(f"bearings/{k}", (a,)) for k in BEARING_UNITS}
    members = []
    for name in f["members"]:
        gm = f["members"][name]
        nodes = [str(x) for x in art.array(f"members/{name}/nodes")]
        members.append((int(gm.attrs["order"]), MemberInfo(
            name, bool(gm.attrs["rotating"]), nodes, art.array(f"members/{name}/z"),
            int(gm.attrs["first_dof"]))))
    members = [m for _, m in sorted(members, key=lambda t: t[0])]
    if sum(m.n_dof for m in members) != n:
        raise InputError(f"members hold {sum(m.n_dof for m in members)} DOFs but /matrices/M "
                         f"is {n}x{n}", file=art.path)
    labels = [str(x) for x in art.array("dofs/labels", (n,))]
    ext_axes = [str(x) for x in art.array("sensors/external_axes")]
    node_index = {nd: m.first_dof + 4 * i for m in members for i, nd in enumerate(m.nodes)}
    name = f.attrs.get("model_name", "")
    battrs = f["bearings"].attrs if "bearings" in f else {}
    bw = float(battrs.get("amplifier_bandwidth_hz", np.nan))
    delay = float(battrs.get("loop_delay_s", 0.0))
    if not (np.isnan(bw) or bw > 0) or not (np.isfinite(delay) and delay >= 0):
        raise InputError(f"/bearings attributes amplifier_bandwidth_hz = {bw:g}, loop_delay_s "
                         f"= {delay:g}: need a bandwidth > 0 (or NaN: ideal) and a delay >= 0",
                         file=art.path)
    return Model(
        name=name.decode() if isinstance(name, bytes) else str(name), members=members,
        dof_labels=labels, M=M, **mats, axes=axes, Bf=Bf, C_internal=C_int,
        external_axes=ext_axes, C_external=C_ext, node_index=node_index, **bearing,
        amplifier_bandwidth_hz=None if np.isnan(bw) else bw, loop_delay_s=delay,
        unbalance=_read_unbalance(art, members[0].nodes if members else []),
    )


MODEL_FORMATS = ("rotor-model", "rotor-diagnosis")  # a diagnosis holds the augmented model


def read_model_artifact(path) -> tuple[Model, str, float, float]:
    """(model, its config text, speed_min_hz, speed_max_hz) of a rotor-model artifact file
    (or of a rotor-diagnosis artifact: its augmented model)."""
    from ..artifacts import Artifact

    with Artifact(path, MODEL_FORMATS) as art:
        model = load_model(art)
        text = art.text("config") if "config" in art.f else ""
        attrs = art.attrs()
    try:
        smin = float(attrs.get("speed_min_hz", 0.0))
        smax = float(attrs.get("speed_max_hz", smin))
    except (TypeError, ValueError):
        raise InputError("attributes speed_min_hz/speed_max_hz are not numbers",
                         file=str(path)) from None
    return model, text, smin, smax
