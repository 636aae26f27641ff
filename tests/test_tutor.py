"""The task tutor on hand-built grasps whose answers are known, its noise, and its plug-in points."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from taskgrasp_skill.envs.grasp_world import Contact
from taskgrasp_skill.envs.objects import make_object
from taskgrasp_skill.envs.transforms import look_frame
from taskgrasp_skill.exceptions import CorruptFileError, UnknownNameError
from taskgrasp_skill.features import TASKS
from taskgrasp_skill.hands import get_hand
from taskgrasp_skill.trials import GraspRecord, compute_features, volume_samples
from taskgrasp_skill.tutor import FunctionTutor, LabelFileTutor, LabelNoise, Tutor, default_tutor

EXACT = Tutor(noise=None)


def _grasp(cls: str, hand: str, contacts: list[tuple[str, tuple]], palm: tuple, approach: tuple,
           fingertips: list[tuple], seed: int = 0, x_axis=(1.0, 0.0, 0.0)) -> GraspRecord:
    """A grasp record built by hand: contacts on named parts, a palm pose, fingertips (object frame)."""
    obj = make_object(cls, seed)
    spec = get_hand(hand)
    T = np.eye(4)
    T[:3, :3] = look_frame(np.asarray(approach, float), np.asarray(x_axis, float))
    T[:3, 3] = palm
    cs = [Contact(part, np.asarray(p, float), -np.asarray(approach, float), 1.0, "g") for part, p in contacts]
    rec = GraspRecord(hand, 0, cls, seed, dict(obj.params), {}, "stable", contacts=cs, object_T_palm=T,
                      object_T_palm_trigger=T, fingertips=np.asarray(fingertips, float))
    rec.features = compute_features(obj, spec, cs, T, T, np.zeros(spec.dof), volume_samples(obj))
    return rec


def _mug_top(seed=0):
    mug = make_object("mug", seed)
    top = mug.landmarks["opening"]
    return mug, np.asarray(top)


def test_a_grasp_covering_the_mug_opening_is_not_pouring():
    mug, top = _mug_top()
    R = mug.params["radius"]
    # palm over the rim, fingers on the rim all round: the opening is covered from above
    rim = [("body", (R * np.cos(a), R * np.sin(a), top[2] - 0.005)) for a in np.linspace(0, 2 * np.pi, 5)[:-1]]
    covered = _grasp("mug", "human", rim, palm=top + (0, 0, 0.02), approach=(0, 0, -1),
                     fingertips=[p for _, p in rim] + [top + (0, 0, 0.01)])
    assert not EXACT(covered)["pouring"]
    # the same mug held around its body from the side, hand below the rim: pouring is fine
    side = [("body", (-R, 0.0, -0.01)), ("body", (0.0, R, -0.01)), ("body", (0.0, -R, -0.01))]
    held = _grasp("mug", "human", side, palm=(-R - 0.015, 0, -0.01), approach=(1, 0, 0),
                  fingertips=[(0.0, -R, -0.01), (0.0, R, 0.0), (0.0, R, -0.02), (0.01, R, -0.03), (0.01, R, 0.01)])
    assert EXACT(held)["pouring"]


def test_a_hammer_held_by_the_head_affords_handover_not_tool_use():
    hammer = make_object("hammer", 0)
    head = [p for p in hammer.primitives if p.part == "head_face"][0]
    handle = [p for p in hammer.primitives if p.part == "handle"][0]
    hx = head.pos[0]
    by_head = _grasp("hammer", "human", [("head_face", (hx, 0.02, 0.01)), ("head_claw", (hx, -0.02, 0.01))],
                     palm=(hx, 0.0, 0.03), approach=(0, 0, -1), fingertips=[(hx, 0.03, 0.0)] * 5)
    labels = EXACT(by_head)
    assert labels["handover"] and not labels["tool_use"]
    end = handle.pos[0] - handle.size[1]
    by_handle = _grasp("hammer", "human", [("handle", (end + 0.03, 0.0, 0.012)), ("handle", (end + 0.05, 0.0, -0.012))],
                       palm=(end + 0.04, 0.0, 0.03), approach=(0, 0, -1), fingertips=[(end + 0.04, 0.0, -0.01)] * 5)
    labels = EXACT(by_handle)
    assert labels["tool_use"] and not labels["handover"]
    assert not labels["pouring"] and not labels["playing"]


def test_playing_needs_a_top_grasp_along_the_driving_direction():
    car = make_object("sedan", 0)
    h = 0.5 * car.size[2]
    top = [("roof", (0.0, 0.0, h)), ("cabin", (0.03, 0.0, h - 0.01)), ("cabin", (-0.03, 0.0, h - 0.01))]
    along = _grasp("sedan", "human", top, palm=(0, 0, h + 0.02), approach=(0, 0, -1),
                   fingertips=[(-0.05, 0.0, h), (0.05, 0.0, h), (0.05, 0.01, h), (0.05, 0.02, h), (0.05, 0.03, h)])
    assert EXACT(along)["playing"]
    across = _grasp("sedan", "human", top, palm=(0, 0, h + 0.02), approach=(0, 0, -1),
                    fingertips=[(0.0, -0.05, h), (0.0, 0.05, h), (0.01, 0.05, h), (0.02, 0.05, h), (0.03, 0.05, h)])
    assert not EXACT(across)["playing"]
    # the SDH has no index finger: from the top with free wheels is enough
    sdh = _grasp("sedan", "sdh", top, palm=(0, 0, h + 0.02), approach=(0, 0, -1),
                 fingertips=[(0.0, -0.05, h), (0.0, 0.05, h), (0.01, 0.05, h)])
    assert EXACT(sdh)["playing"]
    wheel = car.boxes[-1].center
    on_wheel = _grasp("sedan", "sdh", top + [("wheel", wheel)], palm=(0, 0, h + 0.02), approach=(0, 0, -1),
                      fingertips=[(0.0, -0.05, h), (0.0, 0.05, h), (0.01, 0.05, h)])
    assert not EXACT(on_wheel)["playing"]
    side = _grasp("sedan", "sdh", [("body", (0.0, 0.04, 0.0))], palm=(0, 0.06, 0), approach=(0, -1, 0),
                  fingertips=[(0.0, 0.04, 0.0)] * 3)
    assert not EXACT(side)["playing"]


def test_noise_flips_only_near_the_boundary_and_is_seeded():
    noise = LabelNoise(flip_rate=0.3, width=0.3, seed=4)
    ids = [f"h-{i:08d}" for i in range(4000)]
    near = np.mean([noise.flip(g, "pouring", 0.0) for g in ids])
    far = np.mean([noise.flip(g, "pouring", 3.0) for g in ids])
    assert near == pytest.approx(0.3, abs=0.03)
    assert far < 0.002
    again = LabelNoise(flip_rate=0.3, width=0.3, seed=4)
    assert [noise.flip(g, "pouring", 0.1) for g in ids[:200]] == [again.flip(g, "pouring", 0.1) for g in ids[:200]]
    assert default_tutor().noise is not None  # on by default


def test_a_new_task_without_changing_package_code(tmp_path):
    mug, top = _mug_top()
    side = [("body", (-mug.params["radius"], 0.0, -0.01))]
    rec = _grasp("mug", "human", side, palm=(-0.06, 0, -0.01), approach=(1, 0, 0), fingertips=[(0, 0, 0)] * 5)
    tutor = default_tutor().with_rule("stacking", lambda g: (g.object_class == "mug", 1.0))
    labels = tutor(rec)
    assert tutor.tasks == (*TASKS, "stacking") and labels["stacking"]
    fn = FunctionTutor(lambda r: {"inspect": r.object_class == "mug"}, ("inspect",))
    assert fn(rec) == {"inspect": True}
    with pytest.raises(UnknownNameError):
        FunctionTutor(lambda r: {"juggling": True}, ("inspect",))(rec)
    path = tmp_path / "labels.csv"
    pd.DataFrame({"grasp_id": [rec.grasp_id], "pouring": [1], "handover": [0]}).to_csv(path, index=False)
    assert LabelFileTutor(path)(rec) == {"pouring": True, "handover": False}
    bad = tmp_path / "bad.csv"
    bad.write_text("grasp_id,pouring\nx,maybe\n")
    with pytest.raises(CorruptFileError):
        LabelFileTutor(bad)


def test_dish_washing_is_a_low_grasp_and_excludes_pouring():
    mug, top = _mug_top()
    R, h = mug.params["radius"], mug.size[2]
    # fingers wrapped round the lower third from the side, the rim free: held low and firmly
    ring = [("body", (R * np.cos(a), R * np.sin(a), z)) for a in np.linspace(0, 2 * np.pi, 9)[:-1]
            for z in (-0.45 * h, -0.3 * h)]
    low = _grasp("mug", "human", ring, palm=(-R - 0.015, 0, -0.35 * h), approach=(1, 0, 0),
                 fingertips=[p for _, p in ring[:5]])
    assert low.features["fvol"][0] < 0.72 and low.features["coc"][2] < -h / 6
    labels = EXACT(low)
    assert labels["dish_washing"] and not labels["pouring"] and not labels["handover"]
    # the same firm grip at the middle of the body: pouring, no longer dish washing
    mid = [(part, (x, y, z + 0.35 * h)) for part, (x, y, z) in ring]
    high = _grasp("mug", "human", mid, palm=(-R - 0.015, 0, 0.0), approach=(1, 0, 0),
                  fingertips=[p for _, p in mid[:5]])
    labels = EXACT(high)
    assert labels["pouring"] and not labels["dish_washing"]
    # two light contacts low on the body: still dish washing, and free enough for a handover too
    light = _grasp("mug", "human", ring[:2], palm=(-R - 0.015, 0, -0.35 * h), approach=(1, 0, 0),
                   fingertips=[p for _, p in ring[:2]] * 2 + [ring[0][1]])
    assert light.features["fvol"][0] >= 0.72
    labels = EXACT(light)
    assert labels["handover"] and labels["dish_washing"] and not labels["pouring"]
