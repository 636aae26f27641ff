"""ObjectInstance as a robosuite object (`MujocoXMLObject`) that can stand on a table in a robosuite env."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
from robosuite.models.objects import MujocoXMLObject

from taskgrasp_skill.envs.objects.base import ObjectInstance
from taskgrasp_skill.io import cached_file


def robosuite_xml(obj: ObjectInstance, on_rim: bool = False) -> str:
    """robosuite object MJCF: an `object` body with the instance's geoms and the placement sites (`on_rim`: see
    `ObjectInstance.body_element`)."""
    root = ET.Element("mujoco", model=f"{obj.object_class}_{obj.seed}")
    world = ET.SubElement(root, "worldbody")
    outer = ET.SubElement(world, "body")
    body = obj.body_element("object", free=False, on_rim=on_rim)
    for geom in body.iter("geom"):  # robosuite prefixes names itself; keep ours short and unique
        geom.set("name", geom.get("name").removeprefix("object_"))
    outer.append(body)
    half = 0.5 * obj.size
    for name, pos in (("bottom_site", (0, 0, -half[2])), ("top_site", (0, 0, half[2])),
                      ("horizontal_radius_site", (half[0], half[1], 0))):
        ET.SubElement(outer, "site", name=name, pos=" ".join(f"{v:.6g}" for v in pos), size="0.005", rgba="0 0 0 0")
    return ET.tostring(root, encoding="unicode")


class TaskGraspObject(MujocoXMLObject):
    """A generated object (bottle, mug, hammer, sedan) for robosuite scenes; keeps its `instance`. `on_rim`: it
    stands upturned on a stand made with `physics.STAND_CONTYPE` (`ObjectInstance.body_element`)."""

    def __init__(self, name: str, instance: ObjectInstance, on_rim: bool = False):
        self.instance = instance
        self.on_rim = on_rim
        key = f"{instance.object_class}_{instance.seed}" + ("_rim" if on_rim else "")
        path = cached_file("objects", key, robosuite_xml(instance, on_rim))
        super().__init__(path, name=name, joints=[dict(type="free", damping="0.0005")], obj_type="all",
                         duplicate_collision_geoms=False)

    @property
    def horizontal_radius(self) -> float:
        """Radius of the object's footprint, used by robosuite's placement samplers."""
        return float(np.linalg.norm(0.5 * self.instance.size[:2]))
