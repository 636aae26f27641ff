"""The arm's Pinocchio kinematics: palm FK against MuJoCo's, IK reaching reachable poses within limits, bad input."""

import mujoco
import numpy as np
import pytest
from robosuite.utils.mjcf_utils import xml_path_completion

from taskgrasp_skill.exceptions import DimensionError, NonFiniteError
from taskgrasp_skill.hands import get_hand
from taskgrasp_skill.hands.robosuite_gripper import flange_T_base
from taskgrasp_skill.envs.transforms import pose_to_matrix
from taskgrasp_skill.kinematics import ArmKinematics


@pytest.fixture(scope="module")
def panda():
    """MuJoCo's own model of robosuite's Panda: the independent FK."""
    m = mujoco.MjModel.from_xml_path(xml_path_completion("robots/panda/robot.xml"))
    return m, mujoco.MjData(m)


def mujoco_palm(panda, hand, q: np.ndarray) -> np.ndarray:
    """base_T_palm by MuJoCo: the flange body's pose times the mount and the hand's palm frame."""
    m, d = panda
    d.qpos[:7] = q
    mujoco.mj_kinematics(m, d)
    b = m.body("right_hand").id
    base = m.body("base").id
    world_T_flange = np.eye(4)
    world_T_flange[:3, :3], world_T_flange[:3, 3] = d.xmat[b].reshape(3, 3), d.xpos[b]
    world_T_base = np.eye(4)
    world_T_base[:3, :3], world_T_base[:3, 3] = d.xmat[base].reshape(3, 3), d.xpos[base]
    return np.linalg.inv(world_T_base) @ world_T_flange @ flange_T_base(hand) @ pose_to_matrix(hand.palm.pos,
                                                                                                hand.palm.quat)


@pytest.mark.parametrize("name", ["sdh", "armar"])
def test_palm_forward_kinematics_matches_mujoco(panda, name):
    hand = get_hand(name)
    arm = ArmKinematics(hand)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(arm.lower, arm.upper)
        np.testing.assert_allclose(arm.palm_pose(q), mujoco_palm(panda, hand, q), atol=1e-10)


@pytest.mark.parametrize("name", ["sdh", "armar"])
def test_ik_reaches_reachable_poses_within_limits(panda, name):
    """Targets made by FK of random configurations are reached (checked by MuJoCo's FK), within the limits."""
    hand = get_hand(name)
    arm = ArmKinematics(hand)
    rng = np.random.default_rng(1)
    q_home = 0.5 * (arm.lower + arm.upper)
    reached = 0
    for _ in range(15):
        target = mujoco_palm(panda, hand, rng.uniform(0.8 * arm.lower + 0.2 * q_home, 0.8 * arm.upper + 0.2 * q_home))
        res = arm.solve(target, q_home, seed=3)
        assert np.all(res.q >= arm.lower) and np.all(res.q <= arm.upper)
        got = mujoco_palm(panda, hand, res.q)
        pos_err = np.linalg.norm(got[:3, 3] - target[:3, 3])
        rot_err = np.arccos(np.clip((np.trace(got[:3, :3].T @ target[:3, :3]) - 1) / 2, -1, 1))
        if res.success:
            reached += 1
            assert pos_err < 1e-3 and rot_err < 1e-2
        else:
            assert res.position_error >= 1e-3 or res.rotation_error >= 1e-2
    assert reached >= 13  # random restarts find nearly every reachable pose


def test_ik_reports_an_unreachable_pose(panda):
    arm = ArmKinematics(get_hand("sdh"))
    target = np.eye(4)
    target[:3, 3] = [2.0, 0.0, 0.5]  # beyond the arm's reach bound
    assert not arm.within_reach(target)
    res = arm.solve(target, np.zeros(arm.nq), restarts=1)
    assert not res.success and res.position_error > 0.5


def test_bad_configurations_get_typed_errors():
    arm = ArmKinematics(get_hand("sdh"))
    with pytest.raises(DimensionError):
        arm.palm_pose(np.zeros(6))
    with pytest.raises(NonFiniteError):
        arm.solve(np.eye(4), np.full(arm.nq, np.nan))
