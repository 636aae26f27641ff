"""Pinocchio kinematics of robosuite's Panda arm carrying one of our hands: palm FK and damped-least-squares IK.

Pinocchio's MJCF parser reads the Panda's single kinematic tree exactly (FK equal to MuJoCo's to
1e-14); the hand is a fixed frame on the flange at the mount pose the robosuite gripper uses, so the
arm's IK target is the palm frame (approach axis +z) itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

try:  # np.linalg.solve's own kernel without its Python wrapper (a quarter of the call's time on a 6x6 system)
    from numpy.linalg._umath_linalg import solve1 as _solve
except ImportError:  # a numpy that moved its private module: the public call, same result
    _solve = np.linalg.solve

from taskgrasp_skill.exceptions import DimensionError, NonFiniteError
from taskgrasp_skill.hands import HandSpec
from taskgrasp_skill.hands.robosuite_gripper import flange_T_base
from taskgrasp_skill.envs.transforms import pose_to_matrix

FLANGE = "right_hand"  # the Panda body robosuite mounts grippers on


@dataclass
class IKResult:
    """An IK solution: joint angles, whether it converged, and the remaining position/orientation error."""

    q: np.ndarray
    success: bool
    position_error: float
    rotation_error: float
    iterations: int


class ArmKinematics:
    """The Panda's 7 joints and the palm frame of the hand mounted on its flange (base frame = robot base)."""

    def __init__(self, hand: HandSpec):
        from robosuite.utils.mjcf_utils import xml_path_completion

        self.hand = hand
        self.model = pin.buildModelFromMJCF(xml_path_completion("robots/panda/robot.xml"))
        self.data = self.model.createData()
        flange = self.model.getFrameId(FLANGE)
        base_T_palm = pose_to_matrix(hand.palm.pos, hand.palm.quat)
        flange_T_palm = flange_T_base(hand) @ base_T_palm
        placement = self.model.frames[flange].placement * pin.SE3(flange_T_palm[:3, :3], flange_T_palm[:3, 3])
        self.palm = self.model.addFrame(
            pin.Frame("palm", self.model.frames[flange].parentJoint, flange, placement, pin.FrameType.OP_FRAME)
        )
        self.data = self.model.createData()
        self.lower = self.model.lowerPositionLimit.copy()
        self.upper = self.model.upperPositionLimit.copy()
        # reach bound: the shoulder (joint 2's origin, fixed in the base frame) to the palm origin through
        # the chain's rigid segments; no configuration puts the palm farther (triangle inequality)
        pin.forwardKinematics(self.model, self.data, pin.neutral(self.model))
        self._shoulder = self.data.oMi[2].translation.copy()
        chain = range(3, self.model.frames[self.palm].parentJoint + 1)
        self.reach = float(sum(np.linalg.norm(self.model.jointPlacements[j].translation) for j in chain)
                           + np.linalg.norm(self.model.frames[self.palm].placement.translation))

    @property
    def nq(self) -> int:
        """Number of arm joints."""
        return self.model.nq

    def _check(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.nq,):
            raise DimensionError(f"the arm has {self.nq} joints; got shape {q.shape}")
        if not np.all(np.isfinite(q)):
            raise NonFiniteError("arm configuration holds NaN or inf")
        return q

    def within_reach(self, base_T_palm: np.ndarray) -> bool:
        """A necessary condition for IK: the palm's target position lies within the arm's reach bound."""
        return bool(np.linalg.norm(np.asarray(base_T_palm)[:3, 3] - self._shoulder) <= self.reach)

    def palm_pose(self, q: np.ndarray) -> np.ndarray:
        """base_T_palm (4x4) at arm joints q."""
        pin.framesForwardKinematics(self.model, self.data, self._check(q))
        return self.data.oMf[self.palm].homogeneous.copy()

    def solve(
        self,
        base_T_palm: np.ndarray,
        q_init: np.ndarray,
        max_iter: int = 150,
        damping: float = 1e-3,
        pos_tol: float = 1e-3,
        rot_tol: float = 1e-2,
        restarts: int = 4,
        seed: int = 0,
    ) -> IKResult:
        """Damped least-squares IK of the palm frame, within joint limits; random restarts if stuck.

        Written here because Pinocchio offers the Jacobians but no IK solver: each iteration solves
        (J J^T + damping I) dx = err for the 6-D frame error (log map, local frame) and clips to the limits.
        """
        target = pin.SE3(np.asarray(base_T_palm)[:3, :3], np.asarray(base_T_palm)[:3, 3])
        rng = np.random.default_rng(seed)
        best: IKResult | None = None
        starts = [self._check(q_init)] + [rng.uniform(self.lower, self.upper) for _ in range(restarts)]
        # the loop runs some 10^5 times an episode: numpy's per-call overhead dominates 6x6 algebra, so the solve
        # is np.linalg.solve's gufunc called directly (bit for bit its result: scipy's dgesv, a different
        # OpenBLAS build, differs in the last bit on some CPUs, and an episode's physics follows such bits) and
        # the clips are minimum/maximum (np.clip's same values, a third of its cost)
        model, data, palm, lower, upper = self.model, self.data, self.palm, self.lower, self.upper
        reg = damping * np.eye(6)
        for q in starts:
            q = q.copy()
            for it in range(max_iter):
                pin.framesForwardKinematics(model, data, q)
                palm_T_target = data.oMf[palm].actInv(target)
                err = pin.log6(palm_T_target).vector
                v, w = err[:3], err[3:]
                pe, re = math.sqrt(v.dot(v)), math.sqrt(w.dot(w))  # np.linalg.norm's own arithmetic
                if pe < pos_tol and re < rot_tol:
                    break
                J = -pin.Jlog6(palm_T_target) @ pin.computeFrameJacobian(model, data, q, palm, pin.ReferenceFrame.LOCAL)
                dq = -J.T @ _solve(J @ J.T + reg, err)
                q = np.minimum(np.maximum(q + np.minimum(np.maximum(dq, -0.3), 0.3), lower), upper)
            res = IKResult(q, pe < pos_tol and re < rot_tol, pe, re, it + 1)
            if res.success:
                return res
            if best is None or pe + 0.1 * re < best.position_error + 0.1 * best.rotation_error:
                best = res
        assert best is not None
        return best
