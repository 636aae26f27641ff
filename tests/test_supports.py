"""Objects on supports: the robot's risers, and the grasp world that simulates grasps on them."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from taskgrasp_skill.envs.grasp_world import GraspWorld
from taskgrasp_skill.envs.imitation import riser_supports
from taskgrasp_skill.envs.objects import OBJECT_CLASSES, make_object


@pytest.mark.parametrize("cls", OBJECT_CLASSES)
def test_risers_touch_the_parts_they_carry_and_stay_inside_the_footprint(cls):
    obj = make_object(cls, 4)
    supports = riser_supports(obj)
    assert supports, f"a {cls} needs something to stand on"
    lo = -0.5 * np.asarray(obj.size)
    for xy, half, top in supports:
        # a support's top is the bottom of a box of the decomposition above it (within 0.1 mm)
        under = [b for b in obj.boxes if np.all(np.abs(xy - np.asarray(b.center)[:2]) <= np.asarray(b.half_sizes)[:2])]
        assert any(abs((b.center[2] - b.half_sizes[2]) - top) < 1e-4 for b in under)
        assert np.all(np.abs(xy) + half <= -lo[:2] + 1e-9)  # narrower than the object: hands reach under it


def _world(cls: str, supported: bool) -> GraspWorld:
    obj = make_object(cls, 4)
    supports = []
    if supported:
        for xy, half, top in riser_supports(obj):
            supports.append(((xy[0], xy[1], top - 0.04), (half[0], half[1], 0.04), (1.0, 0.0, 0.0, 0.0)))
    return GraspWorld("sdh", obj, supports=supports)


@pytest.mark.parametrize("cls", ["mug", "hammer", "sedan"])
def test_an_object_on_its_supports_rests_under_gravity(cls):
    for supported, expect_fall in ((True, False), (False, True)):
        w = _world(cls, supported)
        w.model.opt.gravity[:] = (0.0, 0.0, -9.81)
        mujoco.mj_forward(w.model, w.data)
        w.step(int(0.5 / w.model.opt.timestep))
        drop = -w.object_pose()[2, 3]
        assert (drop > 0.5) if expect_fall else (abs(drop) < 0.003), (cls, supported, drop)


def _upside_down_world(with_stand: bool) -> GraspWorld:
    """A mug turned upside down in the grasp world, on its stand as the robot's scene builds it (or on nothing)."""
    from taskgrasp_skill.envs.imitation import Q_UPSIDE_DOWN, R_UPSIDE_DOWN

    obj = make_object("mug", 4)
    supports = []
    if with_stand:
        # the stand comes in the world-aligned resting frame; GraspWorld takes supports in the object's frame
        q_object_from_rest = (Q_UPSIDE_DOWN[0], *(-Q_UPSIDE_DOWN[1:]))
        for xy, half, top in riser_supports(obj, upside_down=True):
            centre = R_UPSIDE_DOWN.T @ np.array([xy[0], xy[1], top - 0.04])
            supports.append((centre, (half[0], half[1], 0.04), q_object_from_rest))
    return GraspWorld("sdh", obj, supports=supports, rest=R_UPSIDE_DOWN)


def test_an_upside_down_mug_rests_on_its_rim_on_its_stand():
    for with_stand in (True, False):
        w = _upside_down_world(with_stand)
        # turned: its opening (object +z) points down in the world, its handle (object +x) stays level
        R = w.object_pose()[:3, :3]
        assert R[2, 2] < -0.999 and abs(R[2, 0]) < 1e-6
        w.model.opt.gravity[:] = (0.0, 0.0, -9.81)
        mujoco.mj_forward(w.model, w.data)
        w.step(int(0.5 / w.model.opt.timestep))
        drop = -w.object_pose()[2, 3]
        tilt = np.degrees(np.arccos(np.clip(-w.object_pose()[2, 2], -1.0, 1.0)))
        if with_stand:
            assert abs(drop) < 0.003 and tilt < 2.0, (drop, tilt)  # it stands on its rim, still
        else:
            assert drop > 0.5  # nothing else holds it up


def test_a_rest_that_is_no_rotation_is_refused():
    from taskgrasp_skill.exceptions import DimensionError, InvalidInputError

    obj = make_object("mug", 4)
    with pytest.raises(DimensionError, match="3x3"):
        GraspWorld("sdh", obj, rest=np.eye(4))
    with pytest.raises(InvalidInputError, match="rotation"):
        GraspWorld("sdh", obj, rest=np.diag([1.0, 1.0, -1.0]))  # a mirror, not a turn
    with pytest.raises(InvalidInputError, match="cannot stand upside down"):
        riser_supports(make_object("sedan", 4), upside_down=True)


@pytest.mark.parametrize("cls", ["mug", "bottle"])
def test_a_round_body_on_its_side_rests_on_its_rails(cls):
    """Laid on its side (R_ON_SIDE) on the two rails the scene builds, it lies still; without them it falls."""
    from taskgrasp_skill.envs.imitation import Q_ON_SIDE, R_ON_SIDE

    obj = make_object(cls, 4)
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, R_ON_SIDE.ravel())
    np.testing.assert_allclose(np.abs(q), np.abs(Q_ON_SIDE), atol=1e-12)  # the constant is that turn
    for with_rails in (True, False):
        supports = []
        if with_rails:
            rails = riser_supports(obj, on_side=True)
            assert len(rails) == 2
            q_object_from_rest = (Q_ON_SIDE[0], *(-Q_ON_SIDE[1:]))
            for xy, half, top in rails:
                centre = R_ON_SIDE.T @ np.array([xy[0], xy[1], top - 0.04])
                supports.append((centre, (half[0], half[1], 0.04), q_object_from_rest))
        w = GraspWorld("sdh", obj, supports=supports, rest=R_ON_SIDE)
        assert abs(w.object_pose()[2, 2]) < 1e-9  # its axis lies level
        w.model.opt.gravity[:] = (0.0, 0.0, -9.81)
        mujoco.mj_forward(w.model, w.data)
        w.step(int(0.5 / w.model.opt.timestep))
        drop = -w.object_pose()[2, 3]
        roll = np.degrees(np.arcsin(np.clip(abs(w.object_pose()[2, 2]), 0.0, 1.0)))
        if with_rails:
            assert abs(drop) < 0.003 and roll < 2.0, (drop, roll)  # it lies on both rails, still
        else:
            assert drop > 0.5


def test_only_round_bodies_lie_on_their_side_and_not_upside_down_at_once():
    from taskgrasp_skill.exceptions import InvalidInputError

    with pytest.raises(InvalidInputError, match="cannot lie on its side"):
        riser_supports(make_object("hammer", 4), on_side=True)
    with pytest.raises(InvalidInputError, match="at once"):
        riser_supports(make_object("mug", 4), upside_down=True, on_side=True)
