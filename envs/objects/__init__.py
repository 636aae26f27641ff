"""The four procedural object classes of the paper: bottle, mug, hammer, toy sedan."""

from __future__ import annotations

from taskgrasp_skill.envs.objects.base import ObjectGenerator, ObjectInstance, OrientedBox, Primitive
from taskgrasp_skill.envs.objects.bottle import Bottle
from taskgrasp_skill.envs.objects.hammer import Hammer
from taskgrasp_skill.envs.objects.mug import Mug
from taskgrasp_skill.envs.objects.sedan import Sedan
from taskgrasp_skill.exceptions import check_name

OBJECT_CLASSES = ("bottle", "mug", "hammer", "sedan")
_GENERATORS: dict[str, ObjectGenerator] = {g.name: g for g in (Bottle(), Mug(), Hammer(), Sedan())}


def get_generator(object_class: str) -> ObjectGenerator:
    """The generator of `object_class` (one of OBJECT_CLASSES)."""
    check_name("object class", object_class, OBJECT_CLASSES)
    return _GENERATORS[object_class]


def make_object(object_class: str, seed: int = 0) -> ObjectInstance:
    """A seeded instance of `object_class`."""
    return get_generator(object_class).sample(seed)


__all__ = ["OBJECT_CLASSES", "get_generator", "make_object", "ObjectInstance", "OrientedBox", "Primitive"]
