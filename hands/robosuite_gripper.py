"""The hands as robosuite `GripperModel`s that mount on robosuite's arms (e.g. the Panda).

Registered under the names in `GRIPPER_NAMES`, so `robosuite.make(..., gripper_types="TaskGraspSDHHand")`
works once this module is imported. Actions: one value in [-1, 1] per independent finger joint,
mapped by robosuite onto the joint's range (position servos); coupled joints follow by equality.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
from robosuite.models.grippers import GRIPPER_MAPPING, GripperModel

from taskgrasp_skill.exceptions import check_name
from taskgrasp_skill.hands import HAND_NAMES, HandSpec, get_hand
from taskgrasp_skill.hands.mjcf import _fmt, hand_actuators, hand_body, hand_equalities
from taskgrasp_skill.hands.spec import quat_from_matrix
from taskgrasp_skill.io import cached_file

GRIPPER_NAMES = {"human": "TaskGraspHumanHand", "armar": "TaskGraspArmarHand", "sdh": "TaskGraspSDHHand"}


def flange_T_base(spec: HandSpec) -> np.ndarray:
    """Mount pose of the hand's wrist frame on the arm flange (flange +z points away from the arm).

    The five-fingered hands point their fingers (+x of the wrist frame) along the flange axis; the SDH
    already approaches along its wrist +z.
    """
    T = np.eye(4)
    if spec.five_fingered:
        T[:3, :3] = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])  # R_y(-90 deg)
    return T


def gripper_xml(spec: HandSpec) -> str:
    """robosuite gripper MJCF: the hand body, an `eef` body at the palm frame, force/torque sites."""
    root = ET.Element("mujoco", model=GRIPPER_NAMES[spec.name])
    world = ET.SubElement(root, "worldbody")
    mount = flange_T_base(spec)
    holder = ET.SubElement(world, "body", name="hand_mount", pos="0 0 0", quat="1 0 0 0")
    ET.SubElement(holder, "site", name="ft_frame", pos="0 0 0", size="0.01", rgba="1 0 0 0", type="sphere", group="1")
    ET.SubElement(holder, "inertial", pos="0 0 0", mass="1e-3", diaginertia="1e-6 1e-6 1e-6")
    body = hand_body(spec)
    body.set("pos", _fmt(mount[:3, 3]))
    body.set("quat", _fmt(quat_from_matrix(mount[:3, :3])))
    holder.append(body)
    # robosuite controls the `eef` body's frame: put it at the palm frame, +z along the approach axis.
    eef = ET.SubElement(body, "body", name="eef", pos=_fmt(spec.palm.pos), quat=_fmt(spec.palm.quat))
    for name, pos, quat, rgba in (
        ("grip_site", "0 0 0", "1 0 0 0", "1 0 0 0.5"),
        ("ee_x", "0.1 0 0", "0.707105 0 0.707108 0", "1 0 0 0"),
        ("ee_y", "0 0.1 0", "0.707105 0.707108 0 0", "0 1 0 0"),
        ("ee_z", "0 0 0.1", "1 0 0 0", "0 0 1 0"),
    ):
        ET.SubElement(eef, "site", name=name, pos=pos, quat=quat, size="0.005 0.1" if name != "grip_site" else "0.01",
                      rgba=rgba, type="cylinder" if name != "grip_site" else "sphere", group="1")
    ET.SubElement(eef, "site", name="grip_site_cylinder", pos="0 0 0", size="0.005 10", rgba="0 1 0 0",
                  type="cylinder", group="1")
    root.append(hand_actuators(spec))
    eqs = hand_equalities(spec)
    if eqs:
        eq = ET.SubElement(root, "equality")
        for e in eqs:
            eq.append(e)
    sensor = ET.SubElement(root, "sensor")
    ET.SubElement(sensor, "force", name="force_ee", site="ft_frame")
    ET.SubElement(sensor, "torque", name="torque_ee", site="ft_frame")
    return ET.tostring(root, encoding="unicode")


class TaskGraspHand(GripperModel):
    """Base class of the package's hands as robosuite grippers; subclasses set `hand_name`."""

    hand_name = "sdh"

    def __init__(self, idn=0):
        self.spec = get_hand(self.hand_name)
        super().__init__(cached_file("grippers", self.spec.name, gripper_xml(self.spec)), idn=idn)

    def format_action(self, action):
        """One target per independent joint in [-1, 1] (robosuite maps it onto each joint's range)."""
        action = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        if action.shape != (self.spec.dof,):
            from taskgrasp_skill.exceptions import DimensionError

            raise DimensionError(f"{self.hand_name} hand takes {self.spec.dof} finger actions; got {action.shape}")
        self.current_action = action
        return action

    @property
    def init_qpos(self):
        """Every joint (coupled ones too) at the first preshape's open posture."""
        return self.spec.full_q(self.spec.preshapes[0].open)

    @property
    def speed(self):
        return 0.2

    @property
    def dof(self):
        return self.spec.dof

    @property
    def _important_geoms(self):
        tips = [f"{t.link}_geom" for t in self.spec.fingertips]
        thumb = [g for g in tips if g.startswith("thumb")]
        others = [g for g in tips if not g.startswith("thumb")]
        return {"left_finger": thumb, "right_finger": others, "left_fingerpad": thumb, "right_fingerpad": others}


def _make(hand: str) -> type[TaskGraspHand]:
    return type(GRIPPER_NAMES[hand], (TaskGraspHand,), {"hand_name": hand, "__doc__": f"The {hand} hand on an arm."})


TaskGraspHumanHand = _make("human")
TaskGraspArmarHand = _make("armar")
TaskGraspSDHHand = _make("sdh")
for _cls in (TaskGraspHumanHand, TaskGraspArmarHand, TaskGraspSDHHand):
    GRIPPER_MAPPING[_cls.__name__] = _cls  # robosuite's register_gripper does exactly this


def gripper_name(hand: str) -> str:
    """robosuite gripper type name of a hand."""
    check_name("hand", hand, HAND_NAMES)
    return GRIPPER_NAMES[hand]
