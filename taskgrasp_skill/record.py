"""Rerun recordings of imitation episodes: the MuJoCo scene, body poses per step, probabilities, grasps, outcome.

One `EpisodeRecorder` writes one `.rrd` file per run. Layout inside the file:

* Without `begin_episode`, everything sits at the top level: `world/<body>/<geom>` (static geometry in
  the body frame), `world/<body>` (a `Transform3D` per step for moving bodies, once for welded ones),
  `ghost/<name>/<i>`, `trajectories/<name>`, `plots/<name>` (`BarChart` plus `AnyValues` labels),
  `outcome`, `log` and any scalar path.
* After `begin_episode(name)`, the same tree is written under `episodes/<name>/`, so each episode has
  its own subtree: its own static scene (scenes differ between episodes, and static data cannot be
  replaced per episode), its own `step`/`sim_time` timelines starting at 0, and its own blueprint tab.

Timelines: `step` (sequence) and `sim_time` (duration, seconds). Data logged before any `log_state`
of an episode (and without an explicit step) is static. Wall-clock `log_time` is disabled so that
recordings of the same run are comparable.

Per-step body poses are buffered and sent column-wise (one `send_columns` per body every
`flush_every` steps): logging ~80 transforms per step one `log` call at a time costs ~8 ms a step,
the buffered path ~0.1 ms amortised (see scripts/bench_record.py).
"""

from __future__ import annotations

import os
import uuid
import weakref
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import mujoco
import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from taskgrasp_skill.exceptions import (
    CorruptFileError,
    DimensionError,
    InvalidInputError,
    NonFiniteError,
    UnknownNameError,
)
from taskgrasp_skill.validation import as_2d_finite

__all__ = [
    "EpisodeRecorder",
    "GhostGeom",
    "RecordingSummary",
    "SceneIndex",
    "episode_blueprint",
    "ghost_geoms",
    "read_recording",
]

_G = mujoco.mjtGeom
# Geom types the recorder can draw (MuJoCo enum value -> name); SDF geoms have no renderable data.
GEOM_TYPES: dict[int, str] = {
    int(_G.mjGEOM_PLANE): "plane",
    int(_G.mjGEOM_HFIELD): "hfield",
    int(_G.mjGEOM_SPHERE): "sphere",
    int(_G.mjGEOM_CAPSULE): "capsule",
    int(_G.mjGEOM_ELLIPSOID): "ellipsoid",
    int(_G.mjGEOM_CYLINDER): "cylinder",
    int(_G.mjGEOM_BOX): "box",
    int(_G.mjGEOM_MESH): "mesh",
}
_GEOM_IDS = {name: gid for gid, name in GEOM_TYPES.items()}
# MuJoCo's default geom colour: a geom left at it shows its material's colour instead.
_DEFAULT_RGBA = np.array([0.5, 0.5, 0.5, 1.0], dtype=np.float32)
# MuJoCo draws planes with size 0 as infinite; a finite stand-in is needed for a mesh.
_INFINITE_PLANE_HALF = 5.0
_LEVELS = ("TRACE", "DEBUG", "INFO", "WARN", "ERROR", "CRITICAL")
_SOLID = rr.components.FillMode.Solid


def _wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """MuJoCo quaternions are (w, x, y, z); rerun's are (x, y, z, w)."""
    return q[..., [1, 2, 3, 0]]


def _part(name: str) -> str:
    """Escape one entity-path part (names may hold spaces, slashes, colons)."""
    return rr.escape_entity_path_part(name)


def _rgba_u8(rgba: np.ndarray) -> np.ndarray:
    """Colour in [0, 1] floats -> uint8 RGBA (rerun reads float colours the same, ints avoid ambiguity)."""
    return np.clip(np.round(np.asarray(rgba, dtype=np.float64) * 255.0), 0, 255).astype(np.uint8)


def _check_rgba(rgba: object, name: str) -> np.ndarray:
    """Return `rgba` as 4 floats in [0, 1] (RGB gets alpha 1), or raise a typed error."""
    arr = _finite(rgba, name)
    if arr.shape == (3,):
        arr = np.append(arr, 1.0)
    if arr.shape != (4,):
        raise DimensionError(f"{name} must have 3 or 4 entries; got shape {arr.shape}")
    if np.any(arr < 0) or np.any(arr > 1):
        raise InvalidInputError(f"{name} entries must lie in [0, 1]; got {arr.tolist()}")
    return arr


def _finite(x: object, name: str) -> np.ndarray:
    """Return `x` as a finite float64 array, or raise InvalidInputError / NonFiniteError naming `name`."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be numeric: {exc}") from exc
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} holds NaN or infinite values")
    return arr


def _check_step(step: object) -> int:
    """Return `step` as a non-negative int (bools rejected: they are ints to Python but never a step)."""
    if isinstance(step, bool) or not isinstance(step, (int, np.integer)):
        raise InvalidInputError(f"step must be an int; got {type(step).__name__}")
    if step < 0:
        raise InvalidInputError(f"step must be >= 0; got {step}")
    return int(step)


def _check_time(t: object) -> float:
    """Return `t` as a finite, non-negative float of seconds."""
    value = float(_finite(t, "sim_time"))
    if value < 0:
        raise InvalidInputError(f"sim_time must be >= 0; got {value}")
    return value


def _check_name(name: object, what: str) -> str:
    """Return a non-empty name for one entity-path part."""
    if not isinstance(name, str) or not name.strip():
        raise InvalidInputError(f"{what} must be a non-empty string; got {name!r}")
    return name


def _check_path(path: object) -> str:
    """Return a relative entity path (parts separated by '/'), or raise."""
    if not isinstance(path, str) or not path.strip("/ "):
        raise InvalidInputError(f"entity path must be a non-empty string; got {path!r}")
    return path.strip("/")


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (rerun shades a mesh without normals flat and unlit)."""
    tri = vertices[faces]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_n)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)


def _mesh_archetype(vertices: np.ndarray, faces: np.ndarray, rgba: np.ndarray) -> rr.Mesh3D:
    """A triangle mesh with shading normals and one colour."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
        raise DimensionError(f"mesh vertices must be (N, 3); got shape {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise DimensionError(f"mesh faces must be (M, 3); got shape {faces.shape}")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise InvalidInputError(f"mesh faces index vertices outside [0, {len(vertices)})")
    if not np.all(np.isfinite(vertices)):
        raise NonFiniteError("mesh vertices hold NaN or infinite values")
    return rr.Mesh3D(
        vertex_positions=vertices.astype(np.float32),
        triangle_indices=faces.astype(np.uint32),
        vertex_normals=_vertex_normals(vertices, faces).astype(np.float32),
        albedo_factor=_rgba_u8(rgba),
    )


def _plane_mesh(half_x: float, half_y: float, rgba: np.ndarray) -> rr.Mesh3D:
    """A plane as a two-triangle quad in its local xy-plane."""
    hx = half_x if half_x > 0 else _INFINITE_PLANE_HALF
    hy = half_y if half_y > 0 else _INFINITE_PLANE_HALF
    vertices = np.array([[-hx, -hy, 0.0], [hx, -hy, 0.0], [hx, hy, 0.0], [-hx, hy, 0.0]])
    return _mesh_archetype(vertices, np.array([[0, 1, 2], [0, 2, 3]]), rgba)


def _hfield_mesh(model: mujoco.MjModel, hfield_id: int, rgba: np.ndarray) -> rr.Mesh3D:
    """A height field as a grid mesh (MuJoCo: x over columns, y over rows, z = data * size[2])."""
    nrow, ncol = int(model.hfield_nrow[hfield_id]), int(model.hfield_ncol[hfield_id])
    sx, sy, sz, _ = model.hfield_size[hfield_id]
    adr = int(model.hfield_adr[hfield_id])
    heights = model.hfield_data[adr : adr + nrow * ncol].reshape(nrow, ncol) * sz
    xs = np.linspace(-sx, sx, ncol)
    ys = np.linspace(-sy, sy, nrow)
    gx, gy = np.meshgrid(xs, ys)
    vertices = np.stack([gx.ravel(), gy.ravel(), heights.ravel()], axis=1)
    idx = np.arange(nrow * ncol).reshape(nrow, ncol)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return _mesh_archetype(vertices, faces, rgba)


def _primitive(gtype: int, size: np.ndarray, rgba: np.ndarray) -> Any:
    """The rerun archetype of one primitive geom in its own frame (MuJoCo size conventions)."""
    color = _rgba_u8(rgba)
    name = GEOM_TYPES.get(gtype)
    need = {"plane": 2, "sphere": 1, "capsule": 2, "cylinder": 2, "ellipsoid": 3, "box": 3}
    if name not in need:
        raise UnknownNameError("primitive geom type", name or gtype, need)
    if len(size) < need[name]:
        raise DimensionError(f"a {name} needs {need[name]} size entries; got {len(size)}")
    if np.any(size[: need[name]] < 0):
        raise InvalidInputError(f"{name} size must be non-negative; got {size.tolist()}")
    if name == "plane":
        return _plane_mesh(float(size[0]), float(size[1]), rgba)
    if name == "sphere":
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[color], fill_mode=_SOLID)
    if name == "ellipsoid":
        return rr.Ellipsoids3D(half_sizes=[size[:3]], colors=[color], fill_mode=_SOLID)
    if name == "box":
        return rr.Boxes3D(half_sizes=[size[:3]], colors=[color], fill_mode=_SOLID)
    radius, half = float(size[0]), float(size[1])
    if name == "capsule":
        # MuJoCo capsules are centred on the geom origin; rerun's start at the origin along +z.
        return rr.Capsules3D(
            lengths=[2 * half], radii=[radius], translations=[[0.0, 0.0, -half]], colors=[color], fill_mode=_SOLID
        )
    return rr.Cylinders3D(lengths=[2 * half], radii=[radius], colors=[color], fill_mode=_SOLID)


def _geom_rgba(model: mujoco.MjModel, g: int) -> np.ndarray:
    """The colour MuJoCo shows: the material's unless the geom's rgba was changed from the default."""
    rgba = np.asarray(model.geom_rgba[g], dtype=np.float32)
    mat = int(model.geom_matid[g])
    if mat >= 0 and np.allclose(rgba, _DEFAULT_RGBA):
        return np.asarray(model.mat_rgba[mat], dtype=np.float32)
    return rgba


def _model_mesh(model: mujoco.MjModel, mesh_id: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of one compiled mesh (already in the geom frame, scaled)."""
    if not 0 <= mesh_id < model.nmesh:
        raise InvalidInputError(f"mesh geom references mesh {mesh_id}; the model has {model.nmesh}")
    va, vn = int(model.mesh_vertadr[mesh_id]), int(model.mesh_vertnum[mesh_id])
    fa, fn = int(model.mesh_faceadr[mesh_id]), int(model.mesh_facenum[mesh_id])
    return np.asarray(model.mesh_vert[va : va + vn]), np.asarray(model.mesh_face[fa : fa + fn])


def _model_geom_archetype(model: mujoco.MjModel, g: int, rgba: np.ndarray) -> Any:
    """The archetype of geom `g` of `model` in its own frame."""
    gtype = int(model.geom_type[g])
    if gtype == int(_G.mjGEOM_MESH):
        vertices, faces = _model_mesh(model, int(model.geom_dataid[g]))
        return _mesh_archetype(vertices, faces, rgba)
    if gtype == int(_G.mjGEOM_HFIELD):
        return _hfield_mesh(model, int(model.geom_dataid[g]), rgba)
    if gtype not in GEOM_TYPES:
        gname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"#{g}"
        raise UnknownNameError(f"geom type (geom {gname})", _G(gtype).name, GEOM_TYPES.values())
    return _primitive(gtype, np.asarray(model.geom_size[g], dtype=np.float64), rgba)


@dataclass(frozen=True)
class GhostGeom:
    """One geom of a ghost: MuJoCo type and size, world pose (quaternion wxyz), colour; meshes carry vertices."""

    type: str | int
    size: Sequence[float] | np.ndarray
    pos: Sequence[float] | np.ndarray
    quat: Sequence[float] | np.ndarray
    rgba: Sequence[float] | np.ndarray = (0.2, 0.6, 1.0, 1.0)
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None


def ghost_geoms(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    bodies: Iterable[str | int] | None = None,
    max_group: int = 2,
    rgba: Sequence[float] | None = None,
) -> list[GhostGeom]:
    """The visible geoms of `bodies` (all if None) at their world poses in `data` (run mj_kinematics first)."""
    if bodies is None:
        body_ids = set(range(model.nbody))
    else:
        body_ids = {_body_id(model, b) for b in bodies}
    out: list[GhostGeom] = []
    for g in range(model.ngeom):
        if int(model.geom_bodyid[g]) not in body_ids or int(model.geom_group[g]) > max_group:
            continue
        color = _geom_rgba(model, g)
        if color[3] <= 0:
            continue
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, data.geom_xmat[g])
        gtype = int(model.geom_type[g])
        vertices = faces = None
        if gtype == int(_G.mjGEOM_MESH):
            vertices, faces = _model_mesh(model, int(model.geom_dataid[g]))
        out.append(
            GhostGeom(
                type=gtype,
                size=np.array(model.geom_size[g]),
                pos=np.array(data.geom_xpos[g]),
                quat=quat,
                rgba=color if rgba is None else np.asarray(rgba, dtype=np.float64),
                vertices=None if vertices is None else vertices.copy(),
                faces=None if faces is None else faces.copy(),
            )
        )
    return out


def _body_id(model: mujoco.MjModel, body: str | int) -> int:
    """A body id from a name or an id, or UnknownNameError."""
    if isinstance(body, (int, np.integer)) and not isinstance(body, bool):
        if 0 <= int(body) < model.nbody:
            return int(body)
    elif isinstance(body, str):
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        if bid >= 0:
            return bid
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) or str(i) for i in range(model.nbody)]
    raise UnknownNameError("body", body, names)


def _ghost_item(item: GhostGeom | Sequence[Any], i: int) -> GhostGeom:
    """Accept a GhostGeom or a (type, size, pos, quat_wxyz, rgba) tuple."""
    if isinstance(item, GhostGeom):
        return item
    if not isinstance(item, Sequence) or len(item) != 5:
        raise InvalidInputError(f"ghost geom {i} must be a GhostGeom or (type, size, pos, quat_wxyz, rgba)")
    return GhostGeom(*item)


def _ghost_type(gtype: str | int, i: int) -> int:
    """Resolve a geom type given as a name ('box') or a MuJoCo enum value."""
    if isinstance(gtype, str):
        if gtype.lower() not in _GEOM_IDS or gtype.lower() == "hfield":
            raise UnknownNameError(f"geom type (ghost geom {i})", gtype, [n for n in _GEOM_IDS if n != "hfield"])
        return _GEOM_IDS[gtype.lower()]
    if isinstance(gtype, (int, np.integer)) and not isinstance(gtype, bool) and int(gtype) in GEOM_TYPES:
        if int(gtype) != int(_G.mjGEOM_HFIELD):
            return int(gtype)
    raise UnknownNameError(f"geom type (ghost geom {i})", gtype, [n for n in _GEOM_IDS if n != "hfield"])


def episode_blueprint(prefixes: Sequence[str] = ("",)) -> rrb.Blueprint:
    """A layout per episode prefix ('' = top level): 3-D world/ghost/trajectories, bar charts, text log, scalars."""
    tabs = []
    for prefix in prefixes:
        base = f"/{prefix.strip('/')}" if prefix.strip("/") else ""
        origin = base or "/"
        title = prefix.strip("/").split("/")[-1] if base else "run"
        world = rrb.Spatial3DView(
            name=f"{title}: scene",
            origin=origin,
            contents=[f"+ {base}/world/**", f"+ {base}/ghost/**", f"+ {base}/trajectories/**"],
        )
        charts = [
            rrb.BarChartView(name=label, origin=f"{base}/plots/{plot}")
            for plot, label in (("p_task", "p(task)"), ("p_object", "p(object)"), ("grasp_scores", "grasp scores"))
        ]
        text = rrb.TextLogView(
            name="outcome / log", origin=origin, contents=[f"+ {base}/outcome/**", f"+ {base}/log/**"]
        )
        # TimeSeriesView draws only Scalars, so the whole subtree can be its content.
        scalars = rrb.TimeSeriesView(name="scalars", origin=origin, contents=[f"+ {base}/**"])
        tabs.append(
            rrb.Horizontal(
                world,
                rrb.Vertical(*charts, rrb.Horizontal(text, scalars)),
                column_shares=[3, 2],
                name=title,
            )
        )
    root = tabs[0] if len(tabs) == 1 else rrb.Tabs(*tabs)
    return rrb.Blueprint(root, collapse_panels=False)


@dataclass
class SceneIndex:
    """Where one logged MuJoCo model lives in the recording: entity paths per body and geom, moving bodies."""

    root: str
    model: mujoco.MjModel
    body_paths: dict[int, str]
    geom_paths: dict[int, str]
    moving: np.ndarray  # body ids that get a transform per step
    # Per-step buffers (flushed with send_columns): steps, times, positions (nb, 3), quaternions xyzw (nb, 4).
    _steps: list[int] = field(default_factory=list, repr=False)
    _times: list[float] = field(default_factory=list, repr=False)
    _pos: list[np.ndarray] = field(default_factory=list, repr=False)
    _quat: list[np.ndarray] = field(default_factory=list, repr=False)


def _discard(rec: rr.RecordingStream, tmp: Path) -> None:
    """Close the stream and delete the partial file (run on abort and when a recorder is dropped unclosed)."""
    try:
        rec.disconnect()
    finally:
        tmp.unlink(missing_ok=True)


class EpisodeRecorder:
    """Write one `.rrd` file per run: scenes, body poses, probabilities, ghosts, trajectories, text."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        application_id: str = "taskgrasp_skill",
        recording_id: str | None = None,
        *,
        flush_every: int = 256,
    ) -> None:
        """Open a recording that becomes `path` on `close()` (written to a hidden temporary name until then)."""
        self.path = Path(path)
        if self.path.suffix != ".rrd":
            raise InvalidInputError(f"recording path must end in .rrd; got {self.path.name!r}")
        if isinstance(flush_every, bool) or not isinstance(flush_every, int) or flush_every < 1:
            raise InvalidInputError(f"flush_every must be a positive int; got {flush_every!r}")
        _check_name(application_id, "application_id")
        if recording_id is not None:
            _check_name(recording_id, "recording_id")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.recording_id = recording_id if recording_id is not None else uuid.uuid4().hex
        # Same directory as the final file so the rename on close is atomic.
        self._tmp = self.path.with_name(f".{self.path.name}.{uuid.uuid4().hex[:8]}.partial")
        self._flush_every = flush_every
        self._rec = rr.RecordingStream(application_id, recording_id=self.recording_id)
        self._rec.set_log_time_enabled(False)  # wall-clock time would make runs incomparable
        self._rec.set_log_tick_enabled(False)
        self._rec.save(self._tmp, default_blueprint=episode_blueprint())
        self._rec.send_recording_name(self.path.stem)
        self._finalizer = weakref.finalize(self, _discard, self._rec, self._tmp)
        self._closed = False
        self._prefix = ""
        self._episodes: list[str] = []
        self._toplevel_used = False
        self._scenes: dict[str, SceneIndex] = {}
        self._ghost_sizes: dict[str, int] = {}  # entity -> most geoms it has held
        self._now: tuple[int | None, float | None] = (None, None)  # current (step, sim_time)
        self._stream_time: tuple[int | None, float | None] = (None, None)  # what the stream has set

    # ----------------------------------------------------------------- lifecycle
    def __enter__(self) -> EpisodeRecorder:
        """Return self; the file is finalised on a clean exit and discarded on an exception."""
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        """Close on success; on an exception delete the partial file so nothing half-written is left."""
        if exc_type is None:
            self.close()
        else:
            self.abort()

    @property
    def closed(self) -> bool:
        """Whether close() or abort() has run."""
        return self._closed

    @property
    def episode(self) -> str | None:
        """The current episode name (None before the first `begin_episode`)."""
        return self._episodes[-1] if self._episodes else None

    @property
    def episodes(self) -> tuple[str, ...]:
        """Episode names in the order they were begun."""
        return tuple(self._episodes)

    def flush(self) -> None:
        """Send buffered body poses and wait until the stream has written everything so far."""
        self._check_open()
        for scene in self._scenes.values():
            self._flush_scene(scene)
        self._rec.flush()

    def close(self) -> None:
        """Flush, finish the file (footer included) and rename it to its final name."""
        if self._closed:
            return
        self.flush()
        if self._episodes:
            # The default blueprint went out before any episode was known; replace it with one tab per episode.
            self._rec.send_blueprint(self.blueprint(), make_active=True, make_default=True)
        self._rec.disconnect()
        os.replace(self._tmp, self.path)
        self._closed = True
        self._finalizer.detach()

    def abort(self) -> None:
        """Stop recording and delete the partial file; the final path is left untouched."""
        if self._closed:
            return
        self._closed = True
        self._finalizer()

    def _check_open(self) -> None:
        """Raise if the recorder was closed."""
        if self._closed:
            raise InvalidInputError(f"recorder for {self.path.name} is closed")

    # ----------------------------------------------------------------- episodes and time
    def begin_episode(self, name: str) -> str:
        """Start a new episode subtree `episodes/<name>/` (name escaped as an entity-path part); returns the prefix."""
        self._check_open()
        _check_name(name, "episode name")
        if name in self._episodes:
            raise InvalidInputError(f"episode {name!r} was already recorded in this file")
        for scene in self._scenes.values():
            self._flush_scene(scene)
        self._scenes = {}
        self._episodes.append(name)
        self._prefix = f"episodes/{_part(name)}"
        self._now = (None, None)
        return self._prefix

    def entity(self, path: str) -> str:
        """The full entity path of `path` in the current episode (as stored in the file)."""
        path = _check_path(path)
        if not self._prefix:
            self._toplevel_used = True
            return path
        return f"{self._prefix}/{path}"

    def _log(self, path: str, *archetypes: Any, step: int | None = None, sim_time: float | None = None) -> None:
        """Log at (step, sim_time) if given, else at the current time, else as static."""
        self._check_open()
        if step is not None:
            now = (_check_step(step), None if sim_time is None else _check_time(sim_time))
        elif sim_time is not None:
            raise InvalidInputError("sim_time given without step")
        else:
            now = self._now
        if now[0] is None:
            self._rec.log(path, *archetypes, static=True, strict=True)
            return
        if now != self._stream_time:
            self._rec.set_time("step", sequence=now[0])
            if now[1] is None:
                self._rec.disable_timeline("sim_time")
            else:
                self._rec.set_time("sim_time", duration=now[1])
            self._stream_time = now
        self._rec.log(path, *archetypes, strict=True)

    # ----------------------------------------------------------------- scene and state
    def log_scene(
        self,
        model: mujoco.MjModel,
        root: str = "world",
        skip_bodies: Iterable[str | int] = (),
        *,
        max_group: int = 2,
    ) -> SceneIndex:
        """Log every visible geom of `model` once (static, body frame) under `<root>/<body>/<geom>`."""
        self._check_open()
        if not isinstance(model, mujoco.MjModel):
            raise InvalidInputError(f"model must be a mujoco.MjModel; got {type(model).__name__}")
        root_path = self.entity(root)
        if root_path in self._scenes:
            raise InvalidInputError(
                f"a scene is already logged under {root_path!r}; begin a new episode or pick another root"
            )
        skipped = {_body_id(model, b) for b in skip_bodies}
        body_names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body_{b}" for b in range(model.nbody)]
        body_paths = {b: f"{root_path}/{_part(body_names[b])}" for b in range(model.nbody) if b not in skipped}

        # Build all archetypes first so a bad geom raises before anything of this scene is written.
        geoms: list[tuple[int, str, Any]] = []
        for g in range(model.ngeom):
            b = int(model.geom_bodyid[g])
            if b in skipped or int(model.geom_group[g]) > max_group:
                continue
            rgba = _geom_rgba(model, g)
            if rgba[3] <= 0:
                continue
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom_{g}"
            geoms.append((g, f"{body_paths[b]}/{_part(name)}", _model_geom_archetype(model, g, rgba)))

        for g, path, archetype in geoms:
            pose = rr.Transform3D(
                translation=model.geom_pos[g], quaternion=rr.Quaternion(xyzw=_wxyz_to_xyzw(model.geom_quat[g]))
            )
            self._rec.log(path, pose, archetype, static=True, strict=True)

        # Bodies welded to the world never move, except those under a mocap body (also weldid 0).
        weld = np.asarray(model.body_weldid)
        mocap_root = np.asarray(model.body_mocapid)[np.asarray(model.body_rootid)] >= 0
        moving_mask = (weld != 0) | mocap_root
        moving = np.array([b for b in body_paths if moving_mask[b]], dtype=np.int64)
        scratch = mujoco.MjData(model)
        mujoco.mj_kinematics(model, scratch)  # fixed bodies' poses do not depend on qpos
        for b, path in body_paths.items():
            if not moving_mask[b]:
                pose = rr.Transform3D(
                    translation=scratch.xpos[b], quaternion=rr.Quaternion(xyzw=_wxyz_to_xyzw(scratch.xquat[b]))
                )
                self._rec.log(path, pose, static=True, strict=True)
        scene = SceneIndex(
            root=root_path,
            model=model,
            body_paths=body_paths,
            geom_paths={g: p for g, p, _ in geoms},
            moving=moving,
        )
        self._scenes[root_path] = scene
        return scene

    def _scene_for(self, data: mujoco.MjData, root: str | None) -> SceneIndex:
        """The scene `data` belongs to: by root if given, else by model identity, else the one matching size."""
        if root is not None:
            key = f"{self._prefix}/{_check_path(root)}" if self._prefix else _check_path(root)
            if key not in self._scenes:
                raise UnknownNameError("scene root", root, [s.split("/")[-1] for s in self._scenes])
            return self._scenes[key]
        for scene in self._scenes.values():
            if scene.model is data.model:
                return scene
        sized = [s for s in self._scenes.values() if s.model.nbody == data.xpos.shape[0]]
        if len(sized) == 1:
            return sized[0]
        raise InvalidInputError(
            "cannot tell which logged scene this MjData belongs to; call log_scene first or pass root="
        )

    def log_state(self, data: mujoco.MjData, step: int, sim_time: float, *, root: str | None = None) -> None:
        """Record the world pose of every moving body at (step, sim_time); later logs default to this time."""
        self._check_open()
        if not isinstance(data, mujoco.MjData):
            raise InvalidInputError(f"data must be a mujoco.MjData; got {type(data).__name__}")
        step = _check_step(step)
        sim_time = _check_time(sim_time)
        scene = self._scene_for(data, root)
        if data.xpos.shape[0] != scene.model.nbody:
            raise DimensionError(
                f"data has {data.xpos.shape[0]} bodies; the scene at {scene.root!r} has {scene.model.nbody}"
            )
        pos = data.xpos[scene.moving]  # fancy indexing copies, so later steps cannot alias this buffer
        quat = data.xquat[scene.moving]
        if not (np.isfinite(pos).all() and np.isfinite(quat).all()):
            raise NonFiniteError(f"body poses at step {step} hold NaN or infinite values (simulation diverged?)")
        scene._steps.append(step)
        scene._times.append(sim_time)
        scene._pos.append(pos)
        scene._quat.append(_wxyz_to_xyzw(quat))
        self._now = (step, sim_time)
        if len(scene._steps) >= self._flush_every:
            self._flush_scene(scene)

    def _flush_scene(self, scene: SceneIndex) -> None:
        """Send a scene's buffered poses, one column batch per moving body."""
        if not scene._steps:
            return
        steps = rr.TimeColumn("step", sequence=np.asarray(scene._steps, dtype=np.int64))
        times = rr.TimeColumn("sim_time", duration=np.asarray(scene._times, dtype=np.float64))
        pos = np.stack(scene._pos)  # (T, nb, 3)
        quat = np.stack(scene._quat)
        for j, b in enumerate(scene.moving):
            self._rec.send_columns(
                scene.body_paths[int(b)],
                indexes=[steps, times],
                columns=rr.Transform3D.columns(translation=pos[:, j], quaternion=quat[:, j]),
                strict=True,
            )
        scene._steps, scene._times, scene._pos, scene._quat = [], [], [], []

    # ----------------------------------------------------------------- plots, text, ghosts, paths
    def log_probabilities(
        self, name: str, labels: Sequence[str], probs: Sequence[float] | np.ndarray, step: int | None = None
    ) -> None:
        """A bar chart under `plots/<name>`, with the bar labels and values beside it (AnyValues)."""
        _check_name(name, "plot name")
        values = _finite(probs, f"{name} values")
        if values.ndim != 1 or len(values) == 0:
            raise DimensionError(f"{name} values must be a non-empty 1-D vector; got shape {values.shape}")
        labels = list(labels)
        if len(labels) != len(values) or not all(isinstance(s, str) for s in labels):
            raise InvalidInputError(
                f"{name} needs one string label per value; got {len(labels)} labels for {len(values)} values"
            )
        self._log(
            self.entity(f"plots/{_part(name)}"),
            rr.BarChart(values),
            rr.AnyValues(labels=labels, values=values),
            step=step,
        )

    def log_text(self, path: str, text: str, level: str = "INFO", step: int | None = None) -> None:
        """A TextLog entry at `path` (e.g. 'outcome', 'log') at the current time."""
        if not isinstance(text, str):
            raise InvalidInputError(f"text must be a string; got {type(text).__name__}")
        if not isinstance(level, str) or level.upper() not in _LEVELS:
            raise UnknownNameError("log level", level, _LEVELS)
        self._log(self.entity(path), rr.TextLog(text, level=level.upper()), step=step)

    def log_scalar(self, path: str, value: float, step: int | None = None) -> None:
        """One scalar sample at `path` at the current time (plotted by the time-series view)."""
        v = _finite(value, f"scalar {path}")
        if v.ndim != 0:
            raise DimensionError(f"scalar {path} must be a single number; got shape {v.shape}")
        self._log(self.entity(path), rr.Scalars(float(v)), step=step)

    def log_ghost(
        self, name: str, geoms: Sequence[GhostGeom | Sequence[Any]], alpha: float = 0.35, step: int | None = None
    ) -> None:
        """Semi-transparent geoms at world poses under `ghost/<name>/<i>` (e.g. the chosen grasp before execution)."""
        _check_name(name, "ghost name")
        alpha = float(_finite(alpha, "alpha"))
        if not 0 <= alpha <= 1:
            raise InvalidInputError(f"alpha must lie in [0, 1]; got {alpha}")
        items = [_ghost_item(item, i) for i, item in enumerate(geoms)]
        if not items:
            raise InvalidInputError(f"ghost {name!r} has no geoms")
        logs = []
        for i, item in enumerate(items):
            gtype = _ghost_type(item.type, i)
            pos = _finite(item.pos, f"ghost geom {i} pos")
            quat = _finite(item.quat, f"ghost geom {i} quat")
            if pos.shape != (3,) or quat.shape != (4,):
                raise DimensionError(f"ghost geom {i}: pos must be (3,), quat (4,) wxyz; got {pos.shape}, {quat.shape}")
            norm = np.linalg.norm(quat)
            if norm < 1e-9:
                raise InvalidInputError(f"ghost geom {i} quat has zero norm")
            rgba = _check_rgba(item.rgba, f"ghost geom {i} rgba").copy()
            rgba[3] = alpha
            if gtype == int(_G.mjGEOM_MESH):
                if item.vertices is None or item.faces is None:
                    raise InvalidInputError(f"ghost geom {i} is a mesh but has no vertices/faces")
                archetype = _mesh_archetype(item.vertices, item.faces, rgba)
            else:
                archetype = _primitive(gtype, _finite(item.size, f"ghost geom {i} size").ravel(), rgba)
            pose = rr.Transform3D(translation=pos, quaternion=rr.Quaternion(xyzw=_wxyz_to_xyzw(quat / norm)))
            logs.append((pose, archetype))
        base = self.entity(f"ghost/{_part(name)}")
        for i, (pose, archetype) in enumerate(logs):
            self._log(f"{base}/{i}", pose, archetype, step=step)
        # A re-logged ghost with fewer geoms must not keep showing the old extra ones.
        for i in range(len(logs), self._ghost_sizes.get(base, 0)):
            self._log(f"{base}/{i}", rr.Clear(recursive=False), step=step)
        self._ghost_sizes[base] = max(len(logs), self._ghost_sizes.get(base, 0))

    def log_trajectory(
        self,
        name: str,
        points: np.ndarray | Sequence[Sequence[float]],
        color: Sequence[float] = (1.0, 0.5, 0.0, 1.0),
        radius: float = 0.003,
        step: int | None = None,
    ) -> None:
        """An executed path as a LineStrips3D under `trajectories/<name>`."""
        _check_name(name, "trajectory name")
        pts = as_2d_finite(points, f"trajectory {name}", n_features=3)
        if len(pts) < 2:
            raise DimensionError(f"trajectory {name} needs at least 2 points; got {len(pts)}")
        rgba = _check_rgba(color, "trajectory color")
        r = float(_finite(radius, "radius"))
        if r <= 0:
            raise InvalidInputError(f"radius must be positive; got {r}")
        self._log(
            self.entity(f"trajectories/{_part(name)}"),
            rr.LineStrips3D([pts.astype(np.float32)], colors=[_rgba_u8(rgba)], radii=[r]),
            step=step,
        )

    def blueprint(self) -> rrb.Blueprint:
        """The layout for what has been recorded so far (one tab per episode)."""
        prefixes = ([""] if self._toplevel_used or not self._episodes else []) + [
            f"episodes/{_part(e)}" for e in self._episodes
        ]
        return episode_blueprint(prefixes)


# --------------------------------------------------------------------------- reading back
@dataclass(frozen=True)
class _Row:
    """One logged value of one component: its times per timeline (empty if static) and its row id."""

    times: Mapping[str, float | int]
    row_id: bytes
    value: Any


def _decode(value: Any, component_type: str) -> Any:
    """An Arrow component batch (as Python) -> numpy for numbers, list of str for text, tensor -> array."""
    if value is None:
        return None
    if component_type == "rerun.components.TensorData":
        tensor = value[0]
        return np.asarray(tensor["buffer"]).reshape([int(s) for s in tensor["shape"]])
    if component_type == "rerun.components.Color":
        packed = np.asarray(value, dtype=np.uint32)
        return np.stack([(packed >> s) & 0xFF for s in (24, 16, 8, 0)], axis=-1).astype(np.uint8)
    if isinstance(value, list) and value and all(isinstance(v, str) for v in value):
        return list(value)
    try:
        arr = np.asarray(value)
    except ValueError:  # ragged (e.g. line strips of different lengths)
        return value
    return arr if arr.dtype.kind in "biuf" else value


@dataclass(frozen=True)
class RecordingSummary:
    """What a `.rrd` file holds: entity paths, static ones, time points per timeline, and component values."""

    application_id: str
    recording_id: str
    entity_paths: tuple[str, ...]
    static_paths: frozenset[str]
    components: Mapping[str, tuple[str, ...]]
    time_points: Mapping[str, Mapping[str, int]]
    rows: Mapping[str, Mapping[str, tuple[_Row, ...]]] = field(repr=False)

    @staticmethod
    def _key(path: str) -> str:
        """Entity paths are stored without the leading '/'."""
        return path.strip("/")

    def has(self, path: str) -> bool:
        """Whether anything was logged at `path` (exactly)."""
        return self._key(path) in self.rows

    def under(self, prefix: str) -> tuple[str, ...]:
        """Entity paths at or below `prefix`."""
        p = self._key(prefix)
        return tuple(e for e in self.entity_paths if e == p or e.startswith(p + "/"))

    def n_times(self, path: str, timeline: str = "step") -> int:
        """How many distinct time points `path` has on `timeline` (0 for static-only entities)."""
        return self.time_points.get(self._key(path), {}).get(timeline, 0)

    def series(self, path: str, component: str, timeline: str = "step") -> list[tuple[float | int | None, Any]]:
        """Every logged value of `component` at `path`, ordered by time (None = static)."""
        rows = self._rows(path, component)
        timed = sorted((r for r in rows if timeline in r.times), key=lambda r: (r.times[timeline], r.row_id))
        return [(None, r.value) for r in rows if not r.times] + [(r.times[timeline], r.value) for r in timed]

    def latest(self, path: str, component: str, timeline: str = "step") -> Any:
        """The value a viewer shows at the end of `timeline` (static data wins, as in rerun)."""
        rows = self._rows(path, component)
        static = [r for r in rows if not r.times]
        if static:
            return max(static, key=lambda r: r.row_id).value
        timed = [r for r in rows if timeline in r.times]
        if not timed:
            known = sorted({t for r in rows for t in r.times})
            raise UnknownNameError(f"timeline of {path}:{component}", timeline, known)
        return max(timed, key=lambda r: (r.times[timeline], r.row_id)).value

    def _rows(self, path: str, component: str) -> tuple[_Row, ...]:
        """The rows of one component, or UnknownNameError listing what is there."""
        key = self._key(path)
        if key not in self.rows:
            raise UnknownNameError("entity path", path, self.entity_paths)
        if component not in self.rows[key]:
            raise UnknownNameError(f"component of {key}", component, self.components[key])
        return self.rows[key][component]

    def bar_chart(self, path: str) -> np.ndarray:
        """The latest bar values at `path`."""
        return np.asarray(self.latest(path, "BarChart:values"))

    def bar_labels(self, path: str) -> list[str]:
        """The bar labels logged beside the chart at `path`."""
        return list(self.latest(path, "labels"))

    def texts(self, path: str) -> list[str]:
        """Every TextLog message at `path`, in time order."""
        return [v[0] for _, v in self.series(path, "TextLog:text")]

    def scalar(self, path: str) -> float:
        """The latest scalar at `path`."""
        return float(np.asarray(self.latest(path, "Scalars:scalars")).ravel()[0])

    def pose(self, path: str) -> tuple[np.ndarray, np.ndarray]:
        """The latest (translation (3,), quaternion xyzw (4,)) of the Transform3D at `path` (float32 in the file)."""
        t = np.asarray(self.latest(path, "Transform3D:translation"), dtype=np.float64).reshape(3)
        q = np.asarray(self.latest(path, "Transform3D:quaternion"), dtype=np.float64).reshape(4)
        return t, q

    @property
    def episodes(self) -> tuple[str, ...]:
        """Episode names present (the `episodes/<name>` subtrees)."""
        names = {e.split("/")[1] for e in self.entity_paths if e.startswith("episodes/") and e.count("/") >= 1}
        return tuple(sorted(names))


def read_recording(path: str | os.PathLike[str]) -> RecordingSummary:
    """Read a `.rrd` file (the first recording in it) into a RecordingSummary; no viewer needed."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {path}")
    try:
        reader = rr.chunk.RrdReader(path)
        stores = reader.recordings()
        if not stores:
            raise CorruptFileError(f"{path.name} holds no recording")
        chunks = list(reader.stream(store=stores[0]))
    except CorruptFileError:
        raise
    except Exception as exc:  # the reader raises plain ValueError/OSError on damaged files
        raise CorruptFileError(f"cannot read {path.name}: {exc}") from exc

    rows: dict[str, dict[str, list[_Row]]] = {}
    comp_types: dict[str, dict[str, str]] = {}
    static: set[str] = set()
    stamps: dict[str, dict[str, set[float | int]]] = {}
    for chunk in chunks:
        entity = chunk.entity_path.strip("/")
        if entity.startswith("__"):  # rerun's own properties entity
            continue
        batch = chunk.to_record_batch()
        index_cols: dict[str, np.ndarray] = {}
        data_cols: list[tuple[str, str]] = []
        row_ids: list[bytes] = []
        for fld in batch.schema:
            meta = {k.decode(): v.decode() for k, v in (fld.metadata or {}).items()}
            kind = meta.get("rerun:kind")
            if kind == "control" and "RowId" in fld.name:
                row_ids = batch.column(fld.name).to_pylist()
            elif kind == "index":
                col = batch.column(fld.name)
                if pa.types.is_duration(col.type) or pa.types.is_timestamp(col.type):
                    index_cols[fld.name] = col.cast(pa.int64()).to_numpy() / 1e9  # seconds
                else:
                    index_cols[fld.name] = col.to_numpy()
            elif kind == "data":
                data_cols.append((fld.name, meta.get("rerun:component_type", "")))
        ent_rows = rows.setdefault(entity, {})
        if chunk.is_static:
            static.add(entity)
        ent_stamps = stamps.setdefault(entity, {})
        for name, values in index_cols.items():
            ent_stamps.setdefault(name, set()).update(values.tolist())
        for name, ctype in data_cols:
            comp_types.setdefault(entity, {})[name] = ctype
            for i, value in enumerate(batch.column(name).to_pylist()):
                if value is None:  # this row did not set the component
                    continue
                times = {t: vals[i].item() for t, vals in index_cols.items()}
                ent_rows.setdefault(name, []).append(_Row(times, row_ids[i], _decode(value, ctype)))

    entity_paths = tuple(sorted(rows))
    return RecordingSummary(
        application_id=stores[0].application_id,
        recording_id=stores[0].recording_id,
        entity_paths=entity_paths,
        static_paths=frozenset(static),
        components={e: tuple(sorted(rows[e])) for e in entity_paths},
        time_points={e: {t: len(v) for t, v in stamps.get(e, {}).items()} for e in entity_paths},
        rows={e: {c: tuple(r) for c, r in rows[e].items()} for e in entity_paths},
    )
