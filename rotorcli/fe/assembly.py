"""Global assembly of the multi-shaft finite-element model (eq. 3.14-3.19, Figures 3.3, 3.4, 6.2).

DOFs: the rotor's nodes first, then each secondary shaft's, four per node [x, y, theta, phi].
The model keeps its parts apart so that later stages can rebuild the system for another speed,
bias current or coupling state without re-assembling:

    M q'' + (C - Omega G) q' + (K - Bf diag(kn) Bf^T) q = Bf diag(ki) i + f

``K`` and ``C`` hold members and supports; couplings are kept apart (active and inactive ones)
and added by :func:`rotorcli.fe.modal.system_matrices`. ``kn = -Ky`` (>= 0) is the
magnetic bearings' negative stiffness acting on the relative rotor-minus-shaft displacement
``Bf^T q`` and ``Bf`` distributes a bearing force equally and oppositely onto rotor and shaft
(B_R, B_S of eq. 3.18).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from .elements import (
    DOF_NAMES,
    disc_matrices,
    gyroscopic_matrix,
    mass_matrix,
    section_properties,
    stiffness_matrix,
)

if TYPE_CHECKING:
    from ..config import Rig

X, Y, THETA, PHI = range(4)


@dataclass
class MemberInfo:
    """Where one member sits in the global DOF vector."""

    name: str
    rotating: bool
    nodes: list[str]
    z: np.ndarray  # (n_nodes,) axial node positions, m
    first_dof: int

    @property
    def n_dof(self) -> int:
        return 4 * len(self.nodes)

    @property
    def dofs(self) -> slice:
        return slice(self.first_dof, self.first_dof + self.n_dof)


@dataclass
class Model:
    """Assembled matrices and the tables that say what each row means.

    Shapes: n = number of DOFs; a = number of bearing axes; all matrices SI.
    """

    name: str
    members: list[MemberInfo]
    dof_labels: list[str]
    # M ... C_inactive: dense (n, n) arrays, or CSR arrays for a model assembled sparse
    M: np.ndarray  # (n, n) kg
    K: np.ndarray  # (n, n) N/m, members + supports (no couplings)
    C: np.ndarray  # (n, n) N s/m, structural + supports (no couplings)
    G: np.ndarray  # (n, n) gyroscopic, rotor block only; equation uses -Omega G
    K_active: np.ndarray  # (n, n) stiffness of the couplings marked active
    C_active: np.ndarray  # (n, n) damping of the active couplings
    K_inactive: np.ndarray  # (n, n) stiffness of the couplings marked inactive
    C_inactive: np.ndarray  # (n, n) damping of the inactive couplings
    axes: list[str]  # bearing/internal-sensor axis names, e.g. [x1, y1, x2, y2]
    Bf: np.ndarray  # (n, a) bearing force distribution (+rotor, -shaft)
    kn: np.ndarray  # (a,) negative stiffness -Ky at the nominal bias, N/m
    ki: np.ndarray  # (a,) current gain Ki at the nominal bias, N/A
    bias_current: np.ndarray  # (a,) nominal bias current, A
    bearing_constant: np.ndarray  # (a,) k0 = N^2 Ag mu0 so Ky = -k0 ib^2/g0^3
    gap: np.ndarray  # (a,) nominal gap g0, m
    current_limit: np.ndarray  # (a,) A
    clearance: np.ndarray  # (a,) touchdown clearance, m
    C_internal: np.ndarray  # (a, n) relative displacement rotor - shaft at internal sensors
    external_axes: list[str]
    C_external: np.ndarray  # (e, n) absolute rotor displacement at external sensors
    node_index: dict[str, int] = field(default_factory=dict)  # node -> first global DOF
    # current actuator between demand and coil current (None / 0: ideal); set on a model
    # that `rotor diagnose` augmented with an amplifier lag or loop delay
    amplifier_bandwidth_hz: float | None = None  # first-order lag corner, Hz
    loop_delay_s: float = 0.0  # pure delay, s
    # the rig's declared unbalance set ((rotor node, m e kg m, phase deg), ...) as the config
    # gives it (Rig.unbalance_set); None when not known (a model artifact written before it
    # was stored: rotorcli.synth.model_unbalance reads the config text then)
    unbalance: tuple[tuple[str, float, float], ...] | None = None
    # CSR copies of the dense matrices for the sparse solvers, keyed by name and checked
    # against the dense array they copy (a replaced matrix is converted again; a matrix
    # edited in place is not seen: build a new Model with dataclasses.replace instead)
    _sparse: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def sparse(self, name: str) -> sp.csr_array:
        """Matrix ``name`` (e.g. 'K', 'M', 'Bf') as a CSR array, same units."""
        arr = getattr(self, name)
        if sp.issparse(arr):
            return arr.tocsr()
        hit = self._sparse.get(name)
        if hit is None or hit[0] is not arr:
            hit = (arr, sp.csr_array(arr))
            self._sparse[name] = hit
        return hit[1]

    @property
    def B_unbalance(self) -> np.ndarray:
        """(n, 2 r) input matrix of lateral forces [Fx, Fy] at each of the r rotor nodes."""
        r = self.rotor
        B = np.zeros((self.n_dof, 2 * len(r.nodes)))
        for i in range(len(r.nodes)):
            B[r.first_dof + 4 * i + X, 2 * i] = 1.0
            B[r.first_dof + 4 * i + Y, 2 * i + 1] = 1.0
        return B

    @property
    def n_dof(self) -> int:
        return self.M.shape[0]

    @property
    def is_sparse(self) -> bool:
        """True when the matrices are CSR arrays (``assemble(rig, sparse=True)``)."""
        return sp.issparse(self.M)

    def dense(self, name: str) -> np.ndarray:
        """Matrix ``name`` as a dense array (a copy when the model is sparse)."""
        arr = getattr(self, name)
        return arr.toarray() if sp.issparse(arr) else arr

    @property
    def rotor(self) -> MemberInfo:
        return self.members[0]

    def dof(self, node: str, direction: str) -> int:
        """Global index of ``direction`` (x, y, theta, phi) at ``node``."""
        return self.node_index[node] + DOF_NAMES.index(direction)

    def member(self, name: str) -> MemberInfo:
        return next(m for m in self.members if m.name == name)


class _Triplets:
    """COO triplets of one global matrix, summed in the order they were added."""

    def __init__(self) -> None:
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.vals: list[np.ndarray] = []

    def add(self, rows, cols, vals) -> None:
        self.rows.append(np.asarray(rows, dtype=np.int64).ravel())
        self.cols.append(np.asarray(cols, dtype=np.int64).ravel())
        self.vals.append(np.asarray(vals, dtype=float).ravel())

    def block(self, first: int, A: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
        """Add the sparse block ``A`` (its COO triplets: rows, columns, values) whose first
        row and column sit at ``first``."""
        rows, cols, vals = A
        self.add(rows + first, cols + first, vals)

    def dense_block(self, first: int, A: np.ndarray) -> None:
        r = np.arange(A.shape[0]) + first
        self.add(np.repeat(r, A.shape[1]), np.tile(r, A.shape[0]), A)

    def coo(self, n: int) -> sp.coo_array:
        if not self.rows:
            return sp.coo_array((n, n))
        return sp.coo_array((np.concatenate(self.vals),
                             (np.concatenate(self.rows), np.concatenate(self.cols))),
                            shape=(n, n))


#: :func:`_member_triplets`' results by member content (:func:`_member_key`), at most
#: :data:`MEMBER_CACHE_SIZE` of them
_MEMBER_TRIPLETS: dict[str, dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
MEMBER_CACHE_SIZE = 64


def _member_key(rig: Rig, m) -> str:
    """Everything a member's blocks depend on, as text: the member (its elements, sections,
    damping, rotating) and the materials it uses (JSON: floats written to round-trip)."""
    names = sorted({e.material or m.material for e in m.elements})
    return m.model_dump_json() + "".join(
        f"|{n}:{rig.materials[n].model_dump_json()}" for n in names)


def _member_triplets(rig: Rig, m, n_dof: int
                     ) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """COO triplets (rows, columns, values; read-only) of one member's blocks, local DOF
    numbering: "M", "K", "G" (:func:`_member_blocks`) and "C", its structural (Rayleigh)
    damping. A re-assembly that changes only supports, discs or couplings (a diagnosis
    trying a structural effect does hundreds) takes them from a cache keyed by the
    member's content (:func:`_member_key`): the same arrays, so the same sums."""
    key = _member_key(rig, m)
    hit = _MEMBER_TRIPLETS.get(key)
    if hit is None:
        Mm, Km, Gm = _member_blocks(rig, m, n_dof)
        # structural (Rayleigh) damping of the bare member, before discs and supports
        Cm = m.damping.mass * Mm + m.damping.stiffness * Km
        hit = {}
        for name, A in (("C", Cm), ("M", Mm), ("K", Km), ("G", Gm)):
            c = A.tocoo()
            arrays = (c.row, c.col, c.data)
            for a in arrays:
                a.flags.writeable = False
            hit[name] = arrays
        if len(_MEMBER_TRIPLETS) >= MEMBER_CACHE_SIZE:
            _MEMBER_TRIPLETS.clear()
        _MEMBER_TRIPLETS[key] = hit
    return hit


def _member_blocks(rig: Rig, m, n_dof: int) -> tuple[sp.csr_array, ...]:
    """(M, K, G) of one member's elements, (n_dof, n_dof) CSR, summed element by element."""
    mats: dict[str, list[np.ndarray]] = {"M": [], "K": [], "G": []}
    for e in m.elements:
        mat = rig.materials[e.material or m.material]
        area, inertia = section_properties(e.od, e.id)
        mu = mat.density * area
        ge = gyroscopic_matrix(mu, e.length, e.od, e.id) if m.rotating else np.zeros((8, 8))
        for name, a in (("M", mass_matrix(mu, e.length)),
                        ("K", stiffness_matrix(mat.E, inertia, e.length)), ("G", ge)):
            mats[name].append(np.broadcast_to(a, (e.repeat, 8, 8)))
    n_el = m.n_elements
    rows = 4 * np.arange(n_el)[:, None] + np.arange(8)[None, :]  # (n_el, 8)
    r = np.broadcast_to(rows[:, :, None], (n_el, 8, 8)).ravel()
    c = np.broadcast_to(rows[:, None, :], (n_el, 8, 8)).ravel()
    out = []
    for name in ("M", "K", "G"):
        data = np.concatenate(mats[name]).ravel()
        out.append(sp.coo_array((data, (r, c)), shape=(n_dof, n_dof)).tocsr())
    return tuple(out)


def assemble(rig: Rig, sparse: bool = False) -> Model:
    """Assemble the global model of ``rig`` (already validated).

    Element matrices are summed sparsely (COO, element by element in mesh order). The model
    holds dense (n, n) arrays, with their CSR copies cached (:meth:`Model.sparse`); with
    ``sparse=True`` its matrices M, K, C, G and the couplings' are CSR arrays instead (for a
    large model, whose dense matrices would take most of the memory and time of a build;
    :mod:`rotorcli.fe.modal` and :mod:`rotorcli.fe.response` accept both)."""
    members: list[MemberInfo] = []
    offset = 0
    for m in rig.members:
        z = [m.z0]
        for e in m.elements:
            for _ in range(e.repeat):
                z.append(z[-1] + e.length)
        members.append(MemberInfo(m.name, m.rotating, m.node_names(), np.array(z), offset))
        offset += 4 * (m.n_elements + 1)
    n = offset
    T = {name: _Triplets() for name in ("M", "K", "C", "G")}
    node_index = {name: info.first_dof + 4 * i for info in members for i, name in
                  enumerate(info.nodes)}

    for m, info in zip(rig.members, members, strict=True):
        blocks = _member_triplets(rig, m, info.n_dof)
        for name in ("C", "M", "K", "G"):
            T[name].block(info.first_dof, blocks[name])

    rotor_name = members[0].name
    owner = rig.node_member()
    for d in rig.discs:
        i = node_index[d.node]
        Id, Ip = d.inertias()
        md, gd = disc_matrices(d.mass, Id, Ip)
        T["M"].dense_block(i, md)
        if owner[d.node] == rotor_name:
            T["G"].dense_block(i, gd)

    for sp_ in rig.supports:
        i = node_index[sp_.node]
        kl, cl = sp_.lateral()
        T["K"].dense_block(i, np.array(kl, dtype=float))
        T["C"].dense_block(i, np.array(cl, dtype=float))
        krx, kry = sp_.rotational()
        T["K"].add([i + PHI, i + THETA], [i + PHI, i + THETA], [krx, kry])
        T["C"].add([i + PHI, i + THETA], [i + PHI, i + THETA], [sp_.cr, sp_.cr])

    mats = {name: t.coo(n).tocsr() for name, t in T.items()}

    cpl = {name: _Triplets() for name in ("K_active", "C_active", "K_inactive", "C_inactive")}
    for c in rig.couplings:
        a, b = node_index[c.nodes[0]], node_index[c.nodes[1]]
        kx = c.kxx if c.kxx is not None else c.k
        ky = c.kyy if c.kyy is not None else c.k
        kt, ct = ("K_active", "C_active") if c.active else ("K_inactive", "C_inactive")
        for d, kk in ((X, kx), (Y, ky)):
            _spring(cpl[kt], a + d, b + d, kk)
            _spring(cpl[ct], a + d, b + d, c.c)
    mats.update({name: t.coo(n).tocsr() for name, t in cpl.items()})
    dense = {name: A if sparse else A.toarray() for name, A in mats.items()}

    # magnetic bearings: one column per axis, in the order x1, y1, x2, y2, ...
    bearing_axes: list[tuple[str, object, int]] = []
    for b in rig.magnetic_bearings:
        for d, axis in zip((X, Y), b.axes, strict=True):
            bearing_axes.append((axis, b, d))
    bearing_axes.sort(key=lambda t: _axis_key(t[0]))
    axes = [t[0] for t in bearing_axes]
    Bf = np.zeros((n, len(axes)))
    kn, ki, ib, k0, g0, ilim, clr = (np.zeros(len(axes)) for _ in range(7))
    for j, (_, b, d) in enumerate(bearing_axes):
        Bf[node_index[b.rotor_node] + d, j] = 1.0  # type: ignore[attr-defined]
        Bf[node_index[b.shaft_node] + d, j] = -1.0  # type: ignore[attr-defined]
        ky, kij = b.gains()  # type: ignore[attr-defined]
        kn[j], ki[j] = -ky, kij
        ib[j] = b.bias_current  # type: ignore[attr-defined]
        k0[j] = b.bearing_constant()  # type: ignore[attr-defined]
        g0[j] = b.gap  # type: ignore[attr-defined]
        ilim[j] = b.current_limit  # type: ignore[attr-defined]
        clr[j] = b.clearance  # type: ignore[attr-defined]

    int_rows = sorted(((axis, s, d) for s in rig.sensors.internal
                       for d, axis in zip((X, Y), s.axes, strict=True)),
                      key=lambda t: _axis_key(t[0]))
    internal_axes = [t[0] for t in int_rows]
    if not axes:
        axes = internal_axes
    C_int = np.zeros((len(int_rows), n))
    for r, (_, s, d) in enumerate(int_rows):
        C_int[r, node_index[s.rotor_node] + d] = 1.0
        C_int[r, node_index[s.shaft_node] + d] = -1.0
    ext_rows = sorted(((axis, s, d) for s in rig.sensors.external
                       for d, axis in zip((X, Y), s.axes, strict=True)),
                      key=lambda t: _axis_key(t[0]))
    C_ext = np.zeros((len(ext_rows), n))
    for r, (_, s, d) in enumerate(ext_rows):
        C_ext[r, node_index[s.rotor_node] + d] = 1.0

    labels = [f"{node}.{dn}" for info in members for node in info.nodes for dn in DOF_NAMES]
    model = Model(
        name=rig.name, members=members, dof_labels=labels, **dense, axes=axes,
        Bf=Bf, kn=kn, ki=ki,
        bias_current=ib, bearing_constant=k0, gap=g0, current_limit=ilim, clearance=clr,
        C_internal=C_int, external_axes=[t[0] for t in ext_rows], C_external=C_ext,
        node_index=node_index, unbalance=rig.unbalance_set(),
    )
    for name, A in mats.items():
        model._sparse[name] = (getattr(model, name), A)
    return model


def _spring(T: _Triplets, i: int, j: int, k: float) -> None:
    T.add([i, j, i, j], [i, j, j, i], [k, k, -k, -k])


def _axis_key(axis: str) -> tuple[int, int]:
    return int(axis[1:]), 0 if axis[0] == "x" else 1


def unbalance_vector(model: Model, node: str, me: float, phase_deg: float) -> np.ndarray:
    """Complex force phasor per unit Omega^2, (n,): F = m e Omega^2 e^{j psi} [1, -j] at node.

    The physical force is Re(F e^{j Omega t}) = m e Omega^2 (cos(Omega t + psi),
    sin(Omega t + psi)): a force rotating from x towards y, the spin direction for which the
    gyroscopic matrices of Appendix A stiffen forward whirl.
    """
    f = np.zeros(model.n_dof, dtype=complex)
    i = model.node_index[node]
    p = np.exp(1j * np.deg2rad(phase_deg))
    f[i + X] = me * p
    f[i + Y] = -1j * me * p
    return f
