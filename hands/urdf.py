"""Emit a HandSpec as URDF with <mimic> couplings, for Pinocchio (`buildModelFromUrdf(..., mimic=True)`).

Pinocchio's MJCF parser silently drops joint couplings and every body after the first, so the
kinematics for Pinocchio come from this URDF instead. Sites (palm frame, fingertips) become fixed
child links with the site's name, which Pinocchio exposes as frames.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET

import numpy as np
from scipy.spatial.transform import Rotation

from taskgrasp_skill.hands.spec import Geom, HandSpec, Site, coupled_range


def _fmt(values) -> str:
    return " ".join(f"{float(v):.12g}" for v in values)


def _rpy(quat_wxyz) -> np.ndarray:
    w, x, y, z = quat_wxyz
    with warnings.catch_warnings():  # at gimbal lock scipy zeroes one angle; the rotation stays exact
        warnings.simplefilter("ignore", UserWarning)
        return Rotation.from_quat([x, y, z, w]).as_euler("xyz")  # extrinsic xyz = URDF roll-pitch-yaw


def _origin(parent: ET.Element, pos, quat) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(pos), rpy=_fmt(_rpy(quat)))


def _geometry(parent: ET.Element, g: Geom) -> None:
    """A URDF <collision> for a primitive; capsules become cylinders (URDF has no capsule)."""
    col = ET.SubElement(parent, "collision", name=g.name)
    geo = ET.Element("geometry")
    if g.fromto is not None:
        a, b = np.asarray(g.fromto[:3]), np.asarray(g.fromto[3:])
        axis = b - a
        length = float(np.linalg.norm(axis))
        rot, _ = Rotation.align_vectors([axis / length], [[0.0, 0.0, 1.0]])
        x, y, z, w = rot.as_quat()
        _origin(col, 0.5 * (a + b), (w, x, y, z))
        ET.SubElement(geo, "cylinder", radius=f"{g.size[0]:.9g}", length=f"{length:.9g}")
    else:
        _origin(col, g.pos, g.quat)
        if g.type == "box":
            ET.SubElement(geo, "box", size=_fmt(2 * np.asarray(g.size[:3])))
        elif g.type == "sphere":
            ET.SubElement(geo, "sphere", radius=f"{g.size[0]:.9g}")
        else:
            ET.SubElement(geo, "cylinder", radius=f"{g.size[0]:.9g}", length=f"{2 * g.size[1]:.9g}")
    col.append(geo)


def _inertial(parent: ET.Element, mass: float) -> None:
    inertial = ET.SubElement(parent, "inertial")
    ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=f"{max(mass, 1e-4):.6g}")
    i = max(mass, 1e-4) * 1e-4  # kinematics only: a small, valid inertia
    ET.SubElement(inertial, "inertia", ixx=f"{i:.6g}", iyy=f"{i:.6g}", izz=f"{i:.6g}", ixy="0", ixz="0", iyz="0")


def _site_link(robot: ET.Element, site: Site) -> None:
    link = ET.SubElement(robot, "link", name=site.name)
    _inertial(link, 0.0)
    joint = ET.SubElement(robot, "joint", name=f"{site.name}_fixed", type="fixed")
    ET.SubElement(joint, "parent", link=site.link)
    ET.SubElement(joint, "child", link=site.name)
    _origin(joint, site.pos, site.quat)


def hand_urdf(spec: HandSpec) -> str:
    """URDF text of the hand with a fixed base at its wrist frame (add a free flyer in Pinocchio if needed)."""
    robot = ET.Element("robot", name=f"{spec.name}_hand")
    by_joint = {j.name: j for j in spec.joints}
    mimic = {c.joint: c for c in spec.couplings}
    for link in spec.links:
        el = ET.SubElement(robot, "link", name=link.name)
        _inertial(el, sum(g.mass for g in link.geoms))
        for g in link.geoms:
            _geometry(el, g)
        if link.parent is None:
            continue
        j = link.joint
        joint = ET.SubElement(robot, "joint", name=j.name if j else f"{link.name}_fixed",
                              type="revolute" if j else "fixed")
        ET.SubElement(joint, "parent", link=link.parent)
        ET.SubElement(joint, "child", link=link.name)
        _origin(joint, link.pos, link.quat)
        if j is None:
            continue
        ET.SubElement(joint, "axis", xyz=_fmt(np.asarray(j.axis) / np.linalg.norm(j.axis)))
        lo, hi = coupled_range(mimic[j.name], by_joint[mimic[j.name].source]) if j.name in mimic else j.range
        ET.SubElement(joint, "limit", lower=f"{lo:.12g}", upper=f"{hi:.12g}", effort=f"{spec.force_limits.max():.6g}",
                      velocity="5")
        if j.name in mimic:
            c = mimic[j.name]
            ET.SubElement(joint, "mimic", joint=c.source, multiplier=f"{c.multiplier:.12g}", offset=f"{c.offset:.12g}")
    for site in (spec.palm, *spec.fingertips):
        _site_link(robot, site)
    return ET.tostring(robot, encoding="unicode")
