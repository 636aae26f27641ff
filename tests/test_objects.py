"""Object classes: seeded variation, parts, volumes and box decompositions against Monte Carlo, physics."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from taskgrasp_skill.envs.objects import OBJECT_CLASSES, get_generator, make_object
from taskgrasp_skill.envs.physics import DEFAULT_PHYSICS
from taskgrasp_skill.envs.transforms import quat_wxyz_to_matrix
from taskgrasp_skill.exceptions import InvalidInputError, UnknownNameError

PARTS = {
    "bottle": {"body", "shoulder", "neck", "cap"},
    "mug": {"body", "bottom", "handle"},
    "hammer": {"handle", "head_face", "head_claw"},
    "sedan": {"body", "cabin", "roof", "wheel"},
}
# Realistic bounding boxes (m): longest side and smallest side ranges.
LONGEST = {"bottle": (0.18, 0.32), "mug": (0.09, 0.16), "hammer": (0.2, 0.34), "sedan": (0.12, 0.22)}


def _inside(points: np.ndarray, p) -> np.ndarray:
    """Point-in-primitive test written independently of the package (object frame)."""
    local = (points - np.asarray(p.pos)) @ quat_wxyz_to_matrix(p.quat)
    s = p.size
    if p.type == "box":
        return np.all(np.abs(local) <= np.asarray(s[:3]), axis=1)
    if p.type == "sphere":
        return np.linalg.norm(local, axis=1) <= s[0]
    if p.type == "cylinder":
        return (np.hypot(local[:, 0], local[:, 1]) <= s[0]) & (np.abs(local[:, 2]) <= s[1])
    if p.type == "capsule":
        z = np.clip(local[:, 2], -s[1], s[1])
        return np.linalg.norm(local - np.c_[np.zeros((len(z), 2)), z], axis=1) <= s[0]
    raise AssertionError(p.type)


def _monte_carlo(obj, n=400_000, seed=0):
    rng = np.random.default_rng(seed)
    half = 0.5 * obj.size * 1.02
    pts = rng.uniform(-half, half, size=(n, 3))
    solid = np.zeros(n, bool)
    for p in obj.primitives:
        if p.collide:
            solid |= _inside(pts, p)
    return pts, solid, float(np.prod(2 * half))


@pytest.mark.parametrize("cls", OBJECT_CLASSES)
def test_seeded_variation(cls):
    a, b, c = make_object(cls, 5), make_object(cls, 5), make_object(cls, 6)
    assert a.params == b.params and a.primitives == b.primitives
    assert a.params != c.params
    sizes = np.array([make_object(cls, s).size for s in range(30)])
    assert np.all(sizes.std(axis=0) > 1e-3)  # every dimension varies within the class
    lo, hi = LONGEST[cls]
    assert np.all((sizes.max(axis=1) > lo) & (sizes.max(axis=1) < hi))


@pytest.mark.parametrize("cls", OBJECT_CLASSES)
def test_parts_volume_bbox_and_decomposition(cls):
    obj = make_object(cls, 3)
    assert set(obj.parts) == PARTS[cls]
    pts, solid, box_volume = _monte_carlo(obj)
    mc_volume = solid.mean() * box_volume
    # the mug's wall is a 16-gon of boxes approximating the analytic annulus: allow 6%
    assert obj.volume == pytest.approx(mc_volume, rel=0.06 if cls == "mug" else 0.02)
    # the bounding box is tight: solid points reach within 2 mm of every face and never beyond it
    extent_lo, extent_hi = pts[solid].min(axis=0), pts[solid].max(axis=0)
    np.testing.assert_allclose(extent_hi - extent_lo, obj.size, atol=0.004)
    assert np.all(np.abs(pts[solid]) <= 0.5 * obj.size + 1e-9)
    # the box decomposition covers the solid (up to 2 mm) and its volume ratio is the convexity feature
    covered = np.zeros(solid.sum(), bool)
    for b in obj.boxes:
        covered |= b.contains(pts[solid], margin=0.002)
    assert covered.mean() > 0.995
    assert 0.0 < obj.convexity <= 1.0
    assert obj.eccentricity == pytest.approx(obj.size.min() / obj.size.max())


@pytest.mark.parametrize("cls", OBJECT_CLASSES)
def test_object_rests_on_a_plane(cls):
    obj = make_object(cls, 1)
    root = ET.Element("mujoco")
    root.append(DEFAULT_PHYSICS.option_element())
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "geom", type="plane", size="1 1 0.1", pos=f"0 0 {-0.5 * obj.size[2]}")
    world.append(obj.body_element("obj", pos=(0, 0, 0.002)))
    m = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    d = mujoco.MjData(m)
    for _ in range(750):
        mujoco.mj_step(m, d)
    assert abs(d.qpos[2]) < 0.003  # settled at its bottom, not sunk, not bounced away
    assert np.linalg.norm(d.qvel) < 1e-2
    assert d.qpos[3] > 0.999  # upright
    assert m.body_mass[1] == pytest.approx(obj.mass, rel=1e-5)


def test_objects_as_robosuite_objects_on_a_table():
    from robosuite.models.arenas import TableArena
    from robosuite.models.tasks import ManipulationTask

    from taskgrasp_skill.envs.objects.robosuite_object import TaskGraspObject

    arena = TableArena(table_full_size=(1.2, 0.8, 0.05))
    objs = [TaskGraspObject(c, make_object(c, 2)) for c in OBJECT_CLASSES]
    xs = [-0.42, -0.14, 0.14, 0.42]
    top = arena.table_top_abs[2]
    for x, o in zip(xs, objs):
        o.get_obj().set("pos", f"{x} 0 {top + 0.5 * o.instance.size[2] + 0.002}")
        o.get_obj().set("quat", "0.7071068 0 0 0.7071068" if o.instance.object_class == "hammer" else "1 0 0 0")
    model = ManipulationTask(mujoco_arena=arena, mujoco_robots=[], mujoco_objects=objs).get_model(mode="mujoco")
    data = mujoco.MjData(model)
    for _ in range(500):
        mujoco.mj_step(model, data)
    for x, o in zip(xs, objs):
        pos = data.xpos[model.body(o.root_body).id]
        assert abs(pos[0] - x) < 0.01
        assert pos[2] == pytest.approx(top + 0.5 * o.instance.size[2], abs=0.004)


def test_bad_input():
    with pytest.raises(UnknownNameError, match="bottle, mug, hammer, sedan"):
        make_object("teapot")
    gen = get_generator("mug")
    good = {k: 0.5 * (lo + hi) for k, (lo, hi) in gen.ranges.items()}
    with pytest.raises(InvalidInputError, match="radius"):
        gen.build(**(good | {"radius": -0.01}))
    with pytest.raises(InvalidInputError, match="radius"):
        gen.build(**(good | {"radius": 2.0}))
    with pytest.raises(InvalidInputError, match="spout"):
        gen.build(**(good | {"spout": 0.01}))
    with pytest.raises(InvalidInputError, match="missing"):
        gen.build(radius=0.04)
    assert issubclass(InvalidInputError, ValueError)
