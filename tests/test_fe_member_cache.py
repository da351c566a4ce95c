"""The members' block cache of the FE assembly (rotorcli/fe/assembly.py, _member_triplets):
a re-assembly reuses a member's element sums only while everything they depend on is the
same (the member's elements, sections, damping and rotation, and its materials), and gives
the same matrices bit for bit as an assembly from nothing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rotorcli.config import load_rig
from rotorcli.fe import assembly
from rotorcli.fe.assembly import assemble

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
NAMES = ("M", "K", "C", "G")


def _cold(rig):
    assembly._MEMBER_TRIPLETS.clear()
    return assemble(rig)


def _same(a, b) -> bool:
    return all(getattr(a, n).tobytes() == getattr(b, n).tobytes() for n in NAMES)


@pytest.fixture(params=["thesis_rig.yaml", "overhung_rig.yaml"])
def rig(request):
    return load_rig(CONFIGS / request.param)[0]


def test_cached_assembly_is_the_assembly_from_nothing(rig):
    cold = _cold(rig)
    assert len(assembly._MEMBER_TRIPLETS) == len(rig.members)
    warm = assemble(rig)
    assert _same(cold, warm)
    for blocks in assembly._MEMBER_TRIPLETS.values():  # shared arrays: read-only
        assert not any(a.flags.writeable for arrays in blocks.values() for a in arrays)


def _changed(rig, what: str):
    """A copy of ``rig`` whose last member differs in one respect (the config models are
    frozen: a change is a new object, which may share the rest with the old one)."""
    m = rig.members[-1]
    if what == "section":
        e0 = m.elements[0]
        els = [e0.model_copy(update={"od": e0.od * 1.01}), *m.elements[1:]]
        m2 = m.model_copy(update={"elements": els})
    elif what == "material":
        name = m.elements[0].material or m.material
        mat = rig.materials[name]
        mats = {**rig.materials, name: mat.model_copy(update={"E": mat.E * 1.02})}
        return rig.model_copy(update={"materials": mats})
    else:
        d = m.damping
        m2 = m.model_copy(update={"damping": d.model_copy(
            update={"stiffness": d.stiffness * 2.0 + 1e-5})})
    return rig.model_copy(update={"members": [*rig.members[:-1], m2]})


@pytest.mark.parametrize("what, moved", [("section", ("M", "K", "C")),
                                          ("material", ("K", "C")), ("damping", ("C",))])
def test_a_changed_member_is_assembled_again(rig, what, moved):
    base = _cold(rig)
    r = _changed(rig, what)
    assemble(r)  # fills the cache with the changed member...
    again = assemble(r)
    fresh = _cold(r)  # ...which must give what an assembly from nothing gives
    assert _same(again, fresh)
    for n in NAMES:
        differs = not np.array_equal(getattr(base, n), getattr(again, n))
        assert differs == (n in moved), (what, n)
    # and the unchanged rig still gets its own matrices back from the cache
    assemble(rig)
    assert _same(assemble(rig), base)
