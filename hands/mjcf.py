"""Emit a HandSpec as MJCF: a body tree, its actuators and couplings, with a floating or fixed base."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from taskgrasp_skill.envs.physics import DEFAULT_PHYSICS, HAND_CONAFFINITY, HAND_CONTYPE, PhysicsSettings
from taskgrasp_skill.exceptions import check_name
from taskgrasp_skill.hands.spec import Geom, HandSpec, coupled_range

BASES = ("floating", "fixed")


def _fmt(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def _geom_element(g: Geom, prefix: str, physics: PhysicsSettings) -> ET.Element:
    attrs = {"name": prefix + g.name, "type": g.type, "size": _fmt(g.size), "rgba": _fmt(g.rgba),
             "mass": f"{g.mass:.6g}", "contype": str(HAND_CONTYPE), "conaffinity": str(HAND_CONAFFINITY),
             "group": "0"}
    if g.fromto is not None:
        attrs["fromto"] = _fmt(g.fromto)
    else:
        attrs["pos"] = _fmt(g.pos)
        attrs["quat"] = _fmt(g.quat)
    attrs.update(physics.geom_attrs())
    return ET.Element("geom", attrs)


def hand_body(
    spec: HandSpec, prefix: str = "", physics: PhysicsSettings = DEFAULT_PHYSICS, gravcomp: bool = True
) -> ET.Element:
    """The hand's body tree (root body = base link at the wrist frame) with joints, geoms and sites."""
    ranges = {j.name: j.range for j in spec.joints}
    by_joint = {j.name: j for j in spec.joints}
    for c in spec.couplings:  # a coupled joint's limits are its source's, mapped through the coupling
        ranges[c.joint] = coupled_range(c, by_joint[c.source])
    elements: dict[str, ET.Element] = {}
    root = None
    for link in spec.links:
        body = ET.Element("body", name=prefix + link.name, pos=_fmt(link.pos), quat=_fmt(link.quat))
        if gravcomp:
            body.set("gravcomp", "1")
        if link.joint is not None:
            j = link.joint
            ET.SubElement(body, "joint", name=prefix + j.name, type="hinge", axis=_fmt(j.axis),
                          range=_fmt(ranges[j.name]), limited="true", damping=f"{spec.damping}",
                          solreflimit="0.004 1",  # stiff limits: contact loads must not bend joints past them
                          armature=f"{spec.armature}")
        for g in link.geoms:
            body.append(_geom_element(g, prefix, physics))
        elements[link.name] = body
        if link.parent is None:
            root = body
        else:
            elements[link.parent].append(body)
    for site in (spec.palm, *spec.fingertips):
        ET.SubElement(elements[site.link], "site", name=prefix + site.name, pos=_fmt(site.pos),
                      quat=_fmt(site.quat), size="0.004", rgba="1 0.2 0.2 0.6", group="3")
    assert root is not None
    return root


def hand_actuators(spec: HandSpec, prefix: str = "") -> ET.Element:
    """Force-limited position servos on the independent joints (the closing synergy drives them)."""
    act = ET.Element("actuator")
    for j, kp, limit in zip(spec.independent_joints, spec.gains, spec.force_limits):
        ET.SubElement(act, "position", name=f"{prefix}{j.name}_servo", joint=prefix + j.name, kp=f"{kp:.6g}",
                      ctrlrange=_fmt(j.range), forcerange=_fmt((-limit, limit)))
    return act


def hand_equalities(spec: HandSpec, prefix: str = "") -> list[ET.Element]:
    """Joint equalities implementing the couplings: q_joint = offset + multiplier * q_source."""
    return [
        ET.Element("joint", name=f"{prefix}{c.joint}_mimic", joint1=prefix + c.joint, joint2=prefix + c.source,
                   polycoef=_fmt((c.offset, c.multiplier, 0, 0, 0)), solref="0.005 1")
        for c in spec.couplings
    ]


def hand_mjcf(
    spec: HandSpec,
    base: str = "floating",
    physics: PhysicsSettings = DEFAULT_PHYSICS,
    prefix: str = "",
) -> str:
    """A complete MJCF model of the hand alone; floating = free joint welded to a mocap body."""
    check_name("hand base", base, BASES)
    root = ET.Element("mujoco", model=f"{spec.name}_hand")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    root.append(physics.option_element())
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", pos="0 0 1.5", dir="0 0 -1", directional="true")
    add_hand(root, world, spec, base, prefix, physics)
    return ET.tostring(root, encoding="unicode")


def add_hand(
    root: ET.Element,
    parent: ET.Element,
    spec: HandSpec,
    base: str = "floating",
    prefix: str = "",
    physics: PhysicsSettings = DEFAULT_PHYSICS,
    pos=(0.0, 0.0, 0.0),
    quat=(1.0, 0.0, 0.0, 0.0),
) -> ET.Element:
    """Add the hand (body, servos, couplings and, if floating, its mocap weld) to an MJCF tree."""
    check_name("hand base", base, BASES)
    body = hand_body(spec, prefix, physics)
    body.set("pos", _fmt(pos))
    body.set("quat", _fmt(quat))
    if base == "floating":
        body.insert(0, ET.Element("freejoint", name=f"{prefix}base_free"))
        ET.SubElement(parent, "body", name=f"{prefix}mocap", mocap="true", pos=_fmt(pos), quat=_fmt(quat))
    parent.append(body)
    root.append(hand_actuators(spec, prefix))
    eq = ET.Element("equality")
    for e in hand_equalities(spec, prefix):
        eq.append(e)
    if base == "floating":
        ET.SubElement(eq, "weld", name=f"{prefix}base_weld", body1=f"{prefix}mocap", body2=prefix + spec.links[0].name,
                      relpose="0 0 0 1 0 0 0", solref=_fmt(physics.weld_solref))
    if len(eq):
        root.append(eq)
    return body
