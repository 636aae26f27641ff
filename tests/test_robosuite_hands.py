"""The hands mount on robosuite's Panda as grippers and respond to their actions."""

from __future__ import annotations

import numpy as np
import pytest

robosuite = pytest.importorskip("robosuite")

from taskgrasp_skill.hands import get_hand  # noqa: E402
from taskgrasp_skill.hands.robosuite_gripper import GRIPPER_NAMES  # noqa: E402


@pytest.mark.parametrize("hand", ["sdh", "armar"])
def test_hand_on_panda_closes_on_command(hand):
    spec = get_hand(hand)
    env = robosuite.make("Lift", robots="Panda", gripper_types=GRIPPER_NAMES[hand], has_renderer=False,
                         has_offscreen_renderer=False, use_camera_obs=False, control_freq=20)
    env.reset()
    low, high = env.action_spec
    assert low.shape == (6 + spec.dof,)
    sim = env.sim
    names = [f"gripper0_right_{j.name}" for j in spec.independent_joints]
    adr = [sim.model.get_joint_qpos_addr(n) for n in names]
    action = np.zeros(low.shape)
    action[6:] = 1.0  # every finger joint to the top of its range
    for _ in range(30):
        env.step(action)
    q = sim.data.qpos[adr]
    span = spec.upper - spec.lower
    assert np.all(q > spec.lower + 0.6 * span)  # the fingers moved towards their upper limits
    env.close()
