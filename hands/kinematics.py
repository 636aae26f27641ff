"""Pinocchio models of the hands, built from the URDF emitted by `hands.urdf` (couplings as mimic joints)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from taskgrasp_skill.hands.spec import HandSpec
from taskgrasp_skill.hands.urdf import hand_urdf


@dataclass
class HandKinematics:
    """A hand's Pinocchio model and the map from its independent joints to Pinocchio's configuration."""

    spec: HandSpec
    model: pin.Model
    data: pin.Data
    q_index: np.ndarray  # Pinocchio idx_q of each independent joint, in spec.independent_joints order

    @classmethod
    def build(cls, spec: HandSpec, floating: bool = False) -> "HandKinematics":
        """Load the hand's URDF (mimic joints kept) with a fixed or free-flyer base."""
        xml = hand_urdf(spec)
        model = pin.buildModelFromXML(xml, pin.JointModelFreeFlyer(), True) if floating else pin.buildModelFromXML(
            xml, True
        )
        idx = np.array([model.joints[model.getJointId(j.name)].idx_q for j in spec.independent_joints], dtype=int)
        return cls(spec, model, model.createData(), idx)

    def configuration(self, q: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
        """Pinocchio q from the hand's independent joints (and, if floating, a 7-vector base pose xyz+xyzw)."""
        q = self.spec.check_q(q)
        out = pin.neutral(self.model)
        out[self.q_index] = q
        if base is not None:
            out[:7] = base
        return out

    def frame_placements(self, q: np.ndarray, names: list[str]) -> list[pin.SE3]:
        """World placements of the named frames (sites: palm_frame, *_tip) at independent joints `q`."""
        pin.framesForwardKinematics(self.model, self.data, self.configuration(q))
        return [self.data.oMf[self.model.getFrameId(n)].copy() for n in names]
