"""The natural table: every object stands on one surface as it would at home, at seeded places near its slot."""

from __future__ import annotations

import numpy as np
import pytest

from taskgrasp_skill.envs import SceneConfig, make_imitation_env, scene_named
from taskgrasp_skill.envs.imitation import TABLE_TOP
from taskgrasp_skill.envs.scene import NATURAL_JITTER, PLATFORM
from taskgrasp_skill.exceptions import InvalidInputError, UnknownNameError


def _settled(scene: SceneConfig, seed: int):
    env = make_imitation_env("sdh", scene=scene, demos=[], seed=seed)
    m, d = env.sim.model._model, env.sim.data._data
    geoms = {m.geom(g).name: g for g in range(m.ngeom)}
    out = [(c.name, c.world_T_object.copy(), c.instance.size.copy(), list(c.supports))
           for c in env.candidates()]
    platform = None
    if PLATFORM in geoms:
        g = geoms[PLATFORM]
        platform = d.geom_xpos[g][2] + m.geom_size[g][2]
    risers = [n for n in geoms if n.startswith("riser")]
    env.close()
    return out, platform, risers


def test_on_the_natural_table_every_object_stands_as_at_home_on_one_surface():
    scene = SceneConfig.natural()
    objects, top, risers = _settled(scene, seed=11)
    assert risers == [] and top == pytest.approx(TABLE_TOP + scene.riser_height)
    for (name, world_T_object, size, supports), slot in zip(objects, scene.slots):
        # upright (the mug's opening up, the car on its wheels, the hammer on its side as it lies)
        assert world_T_object[2, 2] > np.cos(np.radians(12)), name
        # resting on the surface: its lowest point on the platform's top (physics, after the settle)
        assert abs(world_T_object[2, 3] - 0.5 * size[2] * world_T_object[2, 2] - top) < 0.012, name
        assert np.all(np.abs(world_T_object[:2, 3] - slot) <= NATURAL_JITTER + 0.01), name
        assert len(supports) == 2  # the table top and the platform, for the skill's grasp check


def test_the_places_are_seeded():
    a, _, _ = _settled(SceneConfig.natural(), seed=11)
    b, _, _ = _settled(SceneConfig.natural(), seed=11)
    c, _, _ = _settled(SceneConfig.natural(), seed=12)
    for (_, pa, _, _), (_, pb, _, _) in zip(a, b):
        np.testing.assert_array_equal(pa, pb)
    assert max(np.abs(pa[:2, 3] - pc[:2, 3]).max() for (_, pa, _, _), (_, pc, _, _) in zip(a, c)) > 0.005


def test_a_natural_table_of_height_zero_is_the_table_top():
    objects, top, risers = _settled(SceneConfig.natural(riser_height=0.0, objects=("mug",)), seed=3)
    assert top is None and risers == []
    (_, world_T_object, size, supports), = objects
    assert abs(world_T_object[2, 3] - 0.5 * size[2] - TABLE_TOP) < 0.005 and len(supports) == 1


def test_the_staged_table_is_the_default_and_unchanged_by_the_new_fields():
    assert SceneConfig() == SceneConfig.staged() == scene_named("staged")
    assert (SceneConfig().stands, SceneConfig().jitter) == ("risers", 0.0)
    assert scene_named("natural") == SceneConfig.natural()


@pytest.mark.parametrize("kwargs, error, match", [
    ({"upside_down": ("mug",)}, InvalidInputError, "kitchen table"),
    ({"on_side": ("bottle",)}, InvalidInputError, "kitchen table"),
    ({"jitter": 0.2}, InvalidInputError, "jitter"),
    ({"jitter": float("nan")}, InvalidInputError, "jitter"),
    ({"riser_height": -0.01}, InvalidInputError, "riser_height"),
    ({"stands": "shelf"}, UnknownNameError, "shelf"),
])
def test_a_bad_natural_table_is_refused(kwargs, error, match):
    with pytest.raises(error, match=match):
        SceneConfig.natural(**kwargs)


def test_an_unknown_scene_name_is_refused():
    with pytest.raises(UnknownNameError, match="kitchen"):
        scene_named("kitchen")
