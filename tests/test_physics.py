"""Grasps hold in MuJoCo: every hand lifts, shakes and holds every object class from its reference grasp."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from taskgrasp_skill.envs.grasp_world import GraspWorld, HoldTest
from taskgrasp_skill.envs.objects import OBJECT_CLASSES, make_object
from taskgrasp_skill.envs.physics import DEFAULT_PHYSICS
from taskgrasp_skill.envs.scripted import reference_grasp
from taskgrasp_skill.hands import HAND_NAMES, get_hand


def _palm_T_object(world: GraspWorld) -> np.ndarray:
    """The object's pose in the palm frame, read straight from MuJoCo's state (not from the package's test)."""
    d, m = world.data, world.model
    palm = m.site("hand_palm_frame").id
    world_T_palm = np.eye(4)
    world_T_palm[:3, :3] = d.site_xmat[palm].reshape(3, 3)
    world_T_palm[:3, 3] = d.site_xpos[palm]
    body = m.body("object").id
    world_T_obj = np.eye(4)
    world_T_obj[:3, :3] = d.xmat[body].reshape(3, 3)
    world_T_obj[:3, 3] = d.xpos[body]
    return np.linalg.inv(world_T_palm) @ world_T_obj


def _grasp(world: GraspWorld) -> None:
    g = reference_grasp(world.hand, world.obj)
    pre = world.hand.preshape(g.preshape)
    assert world.approach(g.world_T_palm_start, np.asarray(pre.open)) is not None
    world.grasp(np.asarray(pre.closed), advance=world.palm_gap())


@pytest.mark.parametrize("hand", HAND_NAMES)
@pytest.mark.parametrize("cls", OBJECT_CLASSES)
@pytest.mark.parametrize("seed", [11, 12])
def test_lift_shake_hold(hand, cls, seed):
    world = GraspWorld(hand, make_object(cls, seed=seed))
    _grasp(world)
    before = _palm_T_object(world)
    z_before = world.data.xpos[world.model.body("object").id][2]
    result = world.lift_shake_hold(HoldTest(lift=0.10))
    after = _palm_T_object(world)
    z_after = world.data.xpos[world.model.body("object").id][2]
    assert z_after - z_before == pytest.approx(0.10, abs=0.01)  # it really went up with the hand
    assert np.linalg.norm(after[:3, 3] - before[:3, 3]) < 0.01  # within 1 cm of where it sat in the palm
    assert result.held and result.in_contact
    assert world.model.opt.gravity[2] == pytest.approx(-9.81)  # the hold was under gravity


def test_a_hand_that_cannot_squeeze_drops_the_object():
    """Negative control: the same grasp with almost no finger force does not hold."""
    weak = replace(get_hand("human"), force_limit=0.002)
    world = GraspWorld(weak, make_object("bottle", seed=11))
    _grasp(world)
    before = _palm_T_object(world)
    result = world.lift_shake_hold()
    assert not result.held
    assert np.linalg.norm(_palm_T_object(world)[:3, 3] - before[:3, 3]) > 0.01


def test_physics_settings_are_applied_in_one_place():
    world = GraspWorld("sdh", make_object("mug", 0))
    m = world.model
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert m.opt.impratio == DEFAULT_PHYSICS.impratio
    colliding = m.geom_contype > 0
    assert np.all(m.geom_condim[colliding] == DEFAULT_PHYSICS.condim)
    np.testing.assert_allclose(m.geom_solref[colliding], [DEFAULT_PHYSICS.solref] * colliding.sum())
    assert np.all(m.body_gravcomp[[m.body(f"hand_{l.name}").id for l in world.hand.links]] == 1)
