"""EpisodeRecorder: a small MuJoCo scene recorded to .rrd and read back against MuJoCo's own state."""

from __future__ import annotations

import gc
import shutil
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
import rerun as rr

from taskgrasp_skill.exceptions import (
    CorruptFileError,
    DimensionError,
    InvalidInputError,
    NonFiniteError,
    UnknownNameError,
)
from taskgrasp_skill.record import EpisodeRecorder, GhostGeom, ghost_geoms, read_recording

XML = """
<mujoco>
  <asset>
    <material name="red" rgba="0.9 0.1 0.1 1"/>
    <mesh name="tetra" vertex="0 0 0  0.1 0 0  0 0.1 0  0 0 0.1"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1" rgba="0.8 0.8 0.8 1"/>
    <geom name="invisible" type="box" size="0.1 0.1 0.1" pos="0 0 -1" rgba="1 1 1 0"/>
    <body name="box" pos="0 0 0.5">
      <freejoint/>
      <geom name="box_geom" type="box" size="0.05 0.04 0.03" material="red"/>
      <geom name="site_like" type="sphere" size="0.01" group="3"/>
    </body>
    <body name="arm" pos="0.3 0 0.4">
      <joint name="hinge" type="hinge" axis="0 1 0"/>
      <geom name="arm_capsule" type="capsule" fromto="0 0 0 0.2 0 0" size="0.02" rgba="0 0.5 1 1"/>
      <geom name="arm_tip" type="mesh" mesh="tetra" pos="0.2 0 0"/>
    </body>
    <body name="post" pos="-0.3 0.2 0.1">
      <geom name="post_cylinder" type="cylinder" size="0.03 0.1" rgba="0.2 0.8 0.2 1"/>
    </body>
    <body name="ball" pos="-0.3 -0.2 0.3">
      <freejoint/>
      <geom name="ball_geom" type="sphere" size="0.04" rgba="1 1 0 1"/>
      <geom name="ball_shell" type="ellipsoid" size="0.05 0.05 0.03" rgba="1 0.5 0 0.5"/>
    </body>
  </worldbody>
</mujoco>
"""

N_STEPS = 12
VISIBLE = {
    "world/world/floor",
    "world/box/box_geom",
    "world/arm/arm_capsule",
    "world/arm/arm_tip",
    "world/post/post_cylinder",
    "world/ball/ball_geom",
    "world/ball/ball_shell",
}


def _xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    """Independent of the module: MuJoCo (w, x, y, z) -> (x, y, z, w)."""
    return np.array([q_wxyz[1], q_wxyz[2], q_wxyz[3], q_wxyz[0]])


def _rerun_cli() -> str | None:
    """The `rerun` console script of this environment (python -m rerun_cli always exits 0)."""
    candidate = Path(sys.executable).with_name("rerun")
    return str(candidate) if candidate.exists() else shutil.which("rerun")


def _blueprint_origins(path: Path) -> set[str]:
    """Every view origin in every blueprint stored in the file (what the viewer will lay out)."""
    reader = rr.chunk.RrdReader(path)
    origins: set[str] = set()
    for store in reader.blueprints():
        for chunk in reader.stream(store=store):
            batch = chunk.to_record_batch()
            if "ViewBlueprint:space_origin" in batch.schema.names:
                origins.update(v[0] for v in batch.column("ViewBlueprint:space_origin").to_pylist() if v)
    return origins


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    """The five-geom test scene."""
    return mujoco.MjModel.from_xml_string(XML)


@pytest.fixture(scope="module")
def recorded(model: mujoco.MjModel, tmp_path_factory: pytest.TempPathFactory):
    """Record one episode: scene, N_STEPS states, plots, text, a ghost and a trajectory; return facts."""
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    data = mujoco.MjData(model)
    data.qvel[6] = 2.0  # spin the hinge so the arm moves
    labels = ["pour", "handover", "tool-use"]
    probs = np.array([0.125, 0.625, 0.25])
    tip_path = []
    with EpisodeRecorder(path) as rec:
        scene = rec.log_scene(model)
        rec.log_text("log", "scene logged")
        for step in range(N_STEPS):
            mujoco.mj_step(model, data)
            rec.log_state(data, step, data.time)
            tip_path.append(data.geom_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "arm_tip")].copy())
            if step == 3:
                rec.log_probabilities("p_task", labels, probs)
        rec.log_probabilities("grasp_scores", ["g0", "g1"], [0.3, 0.9], step=5)
        rec.log_scalar("metrics/slip_mm", 1.25)
        rec.log_ghost(
            "grasp",
            [
                ("box", [0.01, 0.02, 0.03], [0.1, 0.2, 0.3], [1, 0, 0, 0], [0, 0, 1, 1]),
                GhostGeom("capsule", [0.01, 0.05], [0.0, 0.0, 0.5], [0.7071068, 0.7071068, 0, 0]),
            ],
        )
        rec.log_trajectory("tip", np.array(tip_path), (1.0, 0.0, 0.0))
        rec.log_text("outcome", "held after shake", level="WARN")
        final = {
            b: (data.xpos[b].copy(), data.xquat[b].copy()) for b in range(model.nbody)
        }
    return {"path": path, "summary": read_recording(path), "final": final, "labels": labels, "probs": probs,
            "scene": scene}  # fmt: skip


def test_every_visible_geom_has_an_entity_and_skipped_ones_do_not(recorded) -> None:
    summary = recorded["summary"]
    geoms = {p for p in summary.entity_paths if p.count("/") == 2 and p.startswith("world/")}
    assert geoms == VISIBLE  # alpha-0 'invisible' and group-3 'site_like' are absent
    for path in VISIBLE:
        assert path in summary.static_paths
    assert summary.has("world/arm") and summary.has("world/post")


def test_geometry_matches_model_conventions(recorded, model: mujoco.MjModel) -> None:
    summary = recorded["summary"]
    latest = summary.latest
    np.testing.assert_allclose(latest("world/box/box_geom", "Boxes3D:half_sizes")[0], [0.05, 0.04, 0.03], rtol=1e-6)
    # material colour shows through the default geom rgba
    np.testing.assert_allclose(summary.latest("world/box/box_geom", "Boxes3D:colors")[0], [230, 26, 26, 255], atol=1)
    cap = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "arm_capsule")
    half = model.geom_size[cap][1]
    assert summary.latest("world/arm/arm_capsule", "Capsules3D:lengths")[0] == pytest.approx(2 * half, rel=1e-6)
    np.testing.assert_allclose(latest("world/arm/arm_capsule", "Capsules3D:translations")[0], [0, 0, -half], atol=1e-7)
    assert summary.latest("world/post/post_cylinder", "Cylinders3D:lengths")[0] == pytest.approx(0.2, rel=1e-6)
    np.testing.assert_allclose(latest("world/ball/ball_shell", "Ellipsoids3D:half_sizes")[0], [0.05, 0.05, 0.03], rtol=1e-6)
    tip = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "arm_tip")
    t, q = summary.pose("world/arm/arm_tip")
    np.testing.assert_allclose(t, model.geom_pos[tip], atol=1e-6)  # geom pose in the body frame
    np.testing.assert_allclose(q, _xyzw(model.geom_quat[tip]), atol=1e-6)
    assert summary.latest("world/arm/arm_tip", "Mesh3D:vertex_positions").shape == (4, 3)


def test_last_transforms_equal_mujoco_state(recorded, model: mujoco.MjModel) -> None:
    summary = recorded["summary"]
    for name in ("box", "arm", "ball", "post"):
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        t, q = summary.pose(f"world/{name}")
        pos, quat = recorded["final"][b]
        np.testing.assert_allclose(t, pos, atol=1e-6)
        np.testing.assert_allclose(q, _xyzw(quat), atol=1e-6)
    # moving bodies get a time point per step, the welded post none (logged once, static)
    assert summary.n_times("world/arm") == N_STEPS
    assert summary.n_times("world/box", "sim_time") == N_STEPS
    assert summary.n_times("world/post") == 0 and "world/post" in summary.static_paths
    steps = [s for s, _ in summary.series("world/arm", "Transform3D:translation")]
    assert steps == list(range(N_STEPS))


def test_probabilities_labels_text_scalar(recorded) -> None:
    summary = recorded["summary"]
    np.testing.assert_array_equal(summary.bar_chart("plots/p_task"), recorded["probs"])
    assert summary.bar_labels("plots/p_task") == recorded["labels"]
    np.testing.assert_array_equal(summary.latest("plots/p_task", "values"), recorded["probs"])
    assert summary.series("plots/p_task", "BarChart:values")[0][0] == 3  # logged at the state's step
    assert summary.series("plots/grasp_scores", "BarChart:values")[0][0] == 5
    np.testing.assert_array_equal(summary.bar_chart("plots/grasp_scores"), [0.3, 0.9])
    assert summary.texts("outcome") == ["held after shake"]
    assert summary.latest("outcome", "TextLog:level") == ["WARN"]
    assert summary.texts("log") == ["scene logged"]
    assert summary.scalar("metrics/slip_mm") == pytest.approx(1.25)


def test_ghost_and_trajectory(recorded) -> None:
    summary = recorded["summary"]
    assert summary.under("ghost/grasp") == ("ghost/grasp/0", "ghost/grasp/1")
    colors = summary.latest("ghost/grasp/0", "Boxes3D:colors")
    assert colors[0][3] == round(0.35 * 255)
    t, q = summary.pose("ghost/grasp/1")
    np.testing.assert_allclose(t, [0, 0, 0.5], atol=1e-7)
    np.testing.assert_allclose(q, [0.7071068, 0, 0, 0.7071068], atol=1e-6)
    strips = summary.latest("trajectories/tip", "LineStrips3D:strips")
    assert np.asarray(strips).shape == (1, N_STEPS, 3)


def test_blueprint_lays_out_scene_and_plots(recorded) -> None:
    origins = _blueprint_origins(recorded["path"])
    assert {"/", "/plots/p_task", "/plots/p_object", "/plots/grasp_scores"} <= origins


def test_rrd_verify_accepts_the_file(recorded) -> None:
    cli = _rerun_cli()
    if cli is None:
        pytest.skip("rerun console script not installed")
    proc = subprocess.run([cli, "rrd", "verify", str(recorded["path"])], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr


def test_no_absolute_paths_in_the_file(recorded) -> None:
    # chunks may be compressed on disk, so search the decoded values of every store as well as the bytes
    directory = str(recorded["path"].parent)
    assert directory.encode() not in recorded["path"].read_bytes()
    reader = rr.chunk.RrdReader(recorded["path"])
    for store in reader.recordings() + reader.blueprints():
        for chunk in reader.stream(store=store):
            assert directory not in str(chunk.to_record_batch().to_pylist())


def test_crash_mid_episode_leaves_no_file(model: mujoco.MjModel, tmp_path: Path) -> None:
    path = tmp_path / "crash.rrd"
    data = mujoco.MjData(model)
    with pytest.raises(RuntimeError, match="boom"):
        with EpisodeRecorder(path) as rec:
            rec.log_scene(model)
            mujoco.mj_step(model, data)
            rec.log_state(data, 0, data.time)
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []  # neither the final name nor the temporary one
    dropped = EpisodeRecorder(tmp_path / "dropped.rrd")
    dropped.log_text("log", "never closed")
    del dropped
    gc.collect()
    assert list(tmp_path.iterdir()) == []  # an unclosed recorder is discarded, not half-finished


def test_two_recorders_are_independent(model: mujoco.MjModel, tmp_path: Path) -> None:
    data = mujoco.MjData(model)
    a = EpisodeRecorder(tmp_path / "a.rrd", flush_every=2)  # poses reach the file in several column batches
    b = EpisodeRecorder(tmp_path / "b.rrd", recording_id="fixed-id")
    a.log_scene(model)
    b.log_text("log", "only in b")
    for step in range(3):
        mujoco.mj_step(model, data)
        a.log_state(data, step, data.time)
        a.log_probabilities("p_object", ["mug", "bottle"], [0.25, 0.75])
    b.log_probabilities("p_object", ["car"], [1.0], step=7)
    assert not (tmp_path / "a.rrd").exists()  # not renamed before close
    b.close()
    a.close()
    sa, sb = read_recording(tmp_path / "a.rrd"), read_recording(tmp_path / "b.rrd")
    assert sa.recording_id != sb.recording_id and sb.recording_id == "fixed-id"
    assert sa.has("world/box/box_geom") and not sb.has("world/box/box_geom")
    assert sb.texts("log") == ["only in b"] and not sa.has("log")
    assert sa.n_times("plots/p_object") == 3 and sb.n_times("plots/p_object") == 1
    assert [s for s, _ in sa.series("world/box", "Transform3D:translation")] == [0, 1, 2]
    np.testing.assert_allclose(sa.pose("world/box")[0], data.xpos[1], atol=1e-6)
    assert sb.bar_labels("plots/p_object") == ["car"]


def test_episodes_are_separate_subtrees(model: mujoco.MjModel, tmp_path: Path) -> None:
    path = tmp_path / "episodes.rrd"
    with EpisodeRecorder(path) as rec:
        for name, n in (("ep0", 2), ("ep1", 4)):
            rec.begin_episode(name)
            data = mujoco.MjData(model)
            rec.log_scene(model, skip_bodies=["post"])
            for step in range(n):
                mujoco.mj_step(model, data)
                rec.log_state(data, step, data.time)
            rec.log_text("outcome", f"{name} done")
        with pytest.raises(InvalidInputError):
            rec.begin_episode("ep0")
    summary = read_recording(path)
    assert summary.episodes == ("ep0", "ep1")
    assert summary.n_times("episodes/ep0/world/arm") == 2 and summary.n_times("episodes/ep1/world/arm") == 4
    assert summary.texts("episodes/ep1/outcome") == ["ep1 done"]
    assert not summary.under("episodes/ep0/world/post")  # skipped body
    assert not summary.under("world")
    origins = _blueprint_origins(path)
    assert {"/episodes/ep0", "/episodes/ep1", "/episodes/ep0/plots/p_task", "/episodes/ep1/plots/p_task"} <= origins


def test_ghost_geoms_from_model(model: mujoco.MjModel, tmp_path: Path) -> None:
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    geoms = ghost_geoms(model, data, bodies=["arm"])
    assert [int(g.type) for g in geoms] == [int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_MESH)]
    with EpisodeRecorder(tmp_path / "g.rrd") as rec:
        rec.log_ghost("arm", geoms)
        rec.log_ghost("arm", geoms[:1])  # fewer geoms: the extra one is cleared
    summary = read_recording(tmp_path / "g.rrd")
    t, _ = summary.pose("ghost/arm/0")
    capsule = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "arm_capsule")
    np.testing.assert_allclose(t, data.geom_xpos[capsule], atol=1e-6)
    assert "Mesh3D:vertex_positions" in summary.components["ghost/arm/1"]


def test_bad_input_raises_typed_errors(model: mujoco.MjModel, tmp_path: Path) -> None:
    data = mujoco.MjData(model)
    with pytest.raises(InvalidInputError):
        EpisodeRecorder(tmp_path / "x.txt")
    rec = EpisodeRecorder(tmp_path / "bad.rrd")
    try:
        with pytest.raises(InvalidInputError):
            rec.log_state(data, 0, 0.0)  # no scene logged yet
        rec.log_scene(model)
        with pytest.raises(InvalidInputError):
            rec.log_scene(model)  # same root twice in one episode
        with pytest.raises(UnknownNameError):
            rec.log_scene(model, root="other", skip_bodies=["nope"])
        with pytest.raises(InvalidInputError):
            rec.log_state(data, -1, 0.0)
        with pytest.raises(NonFiniteError):
            rec.log_state(data, 0, float("nan"))
        broken = mujoco.MjData(model)
        mujoco.mj_kinematics(model, broken)
        broken.xpos[1, 0] = np.nan
        with pytest.raises(NonFiniteError):
            rec.log_state(broken, 0, 0.0)
        with pytest.raises(InvalidInputError):
            rec.log_probabilities("p_task", ["a"], [0.5, 0.5])
        with pytest.raises(NonFiniteError):
            rec.log_probabilities("p_task", ["a", "b"], [0.5, np.nan])
        with pytest.raises(DimensionError):
            rec.log_probabilities("p_task", ["a"], [[0.5]])
        with pytest.raises(UnknownNameError):
            rec.log_text("log", "x", level="LOUD")
        with pytest.raises(NonFiniteError):
            rec.log_scalar("s", float("inf"))
        with pytest.raises(UnknownNameError):
            rec.log_ghost("g", [("torus", [0.1], [0, 0, 0], [1, 0, 0, 0], [1, 0, 0, 1])])
        with pytest.raises(DimensionError):
            rec.log_ghost("g", [("box", [0.1, 0.1, 0.1], [0, 0], [1, 0, 0, 0], [1, 0, 0, 1])])
        with pytest.raises(InvalidInputError):
            rec.log_ghost("g", [("box", [0.1, 0.1, 0.1], [0, 0, 0], [0, 0, 0, 0], [1, 0, 0, 1])])
        with pytest.raises(DimensionError):
            rec.log_trajectory("t", np.zeros((5, 2)), (1, 0, 0))
        with pytest.raises(NonFiniteError):
            rec.log_trajectory("t", [[0, 0, 0], [np.nan, 0, 0]], (1, 0, 0))
        with pytest.raises(InvalidInputError):
            rec.log_trajectory("t", np.zeros((3, 3)), (2, 0, 0))
    finally:
        rec.abort()
    assert not (tmp_path / "bad.rrd").exists()
    with pytest.raises(InvalidInputError):
        rec.log_text("log", "after close")
    junk = tmp_path / "junk.rrd"
    junk.write_bytes(b"not a recording")
    with pytest.raises(CorruptFileError):
        read_recording(junk)
    with pytest.raises(FileNotFoundError):
        read_recording(tmp_path / "missing.rrd")
