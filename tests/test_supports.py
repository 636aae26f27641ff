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
