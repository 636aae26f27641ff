"""Experiment II (Sec. VI-D, Fig. 11): likelihood maps of the grasp position npos on the unit sphere.

For each (hand, task) the all-feature network (npos may not be among the selected features) gives
p(npos = x | T = 1, obcl = c) at the centres of a lat-long grid (`TaskNetwork.density`) and p(obcl = c | T = 1).
What is drawn, per task and class, is the joint

    L(x; task, c) = p_S2(x | T = 1, c) * p(c | T = 1),   p_S2 = p(x | T = 1, c) / integral over the sphere,

so for each task the maps of the four classes together integrate to 1 over the sphere, and a class the task
does not afford (p(c | T = 1) ~ 0) is dark all over: the paper's "pouring excludes the hammer and the sedan".
The shaded pictures divide L by its maximum over every task and class of the hand ("normalized across all
five tasks and four object classes"), so the brightest cell of the whole figure is 1.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from taskgrasp_skill.envs.objects import OBJECT_CLASSES, ObjectInstance

__all__ = ["SphereGrid", "VIEWS", "cap_mean", "class_maps", "normalise_maps", "object_outline", "plot_fig11",
           "sphere_grid", "sphere_image"]

# Two opposite views show the whole sphere: from the front right above, and from the back left below.
VIEWS = ((-55.0, 25.0), (125.0, -25.0))  # (azimuth, elevation) of the viewer, degrees


@dataclass(frozen=True)
class SphereGrid:
    """Cell centres of an equal-angle lat-long grid on the unit sphere and the exact cell areas."""

    lat: np.ndarray  # (n_lat,) radians, -pi/2..pi/2
    lon: np.ndarray  # (n_lon,) radians, -pi..pi
    areas: np.ndarray  # (n_lat, n_lon) steradians; sums to 4 pi

    @property
    def points(self) -> np.ndarray:
        """(n_lat * n_lon, 3) unit vectors of the cell centres, latitude-major."""
        la, lo = np.meshgrid(self.lat, self.lon, indexing="ij")
        return np.column_stack([(np.cos(la) * np.cos(lo)).ravel(), (np.cos(la) * np.sin(lo)).ravel(),
                                np.sin(la).ravel()])

    @property
    def shape(self) -> tuple[int, int]:
        """(n_lat, n_lon)."""
        return len(self.lat), len(self.lon)


def sphere_grid(n_lat: int, n_lon: int) -> SphereGrid:
    """The grid with n_lat x n_lon cells; cell area = dlon * (sin(top) - sin(bottom))."""
    edges = np.linspace(-np.pi / 2, np.pi / 2, n_lat + 1)
    lon_edges = np.linspace(-np.pi, np.pi, n_lon + 1)
    areas = np.outer(np.diff(np.sin(edges)), np.diff(lon_edges))
    return SphereGrid(0.5 * (edges[1:] + edges[:-1]), 0.5 * (lon_edges[1:] + lon_edges[:-1]), areas)


def class_maps(net: object, grid: SphereGrid, classes: Sequence[str] = OBJECT_CLASSES) -> dict[str, np.ndarray]:
    """density (C, n_lat, n_lon) = p(npos | T = 1, obcl = c) and p_obcl (C,) = p(obcl = c | T = 1) of one network."""
    pts = grid.points
    dens = np.stack([net.density("npos", pts, {"obcl": c, "T": 1}).reshape(grid.shape) for c in classes])
    post = net.posterior("obcl", {"T": 1})
    states = list(net.variables_["obcl"].states)
    p_obcl = np.array([post[states.index(c)] for c in classes])
    return {"density": dens, "p_obcl": p_obcl}


DISPLAY_PERCENTILE, DISPLAY_DECADES = 99.0, 2.0


def normalise_maps(density: np.ndarray, p_obcl: np.ndarray, areas: np.ndarray) -> dict[str, np.ndarray]:
    """From raw densities (T, C, n_lat, n_lon) and p(obcl | T) (T, C): sphere integrals, L, L / max L, display.

    `display` is the figure's colour value on one scale shared by every task and class: log10(L / s) mapped
    from -DISPLAY_DECADES..0 to 0..1 and clipped, s (`scale`) the DISPLAY_PERCENTILE-th percentile of L over
    all cells of all maps. The npos mixtures have narrow components (many grasps share one approach
    direction) whose peaks lie orders of magnitude above the rest, so on a linear scale up to max L nearly
    every map would look black.
    """
    integral = np.einsum("tcij,ij->tc", density, areas)
    likelihood = density / integral[..., None, None] * p_obcl[..., None, None]
    top = float(np.nanmax(likelihood))
    scale = float(np.nanpercentile(likelihood, DISPLAY_PERCENTILE))
    with np.errstate(divide="ignore", invalid="ignore"):
        display = np.clip(1.0 + np.log10(likelihood / scale) / DISPLAY_DECADES, 0.0, 1.0)
    display[~np.isfinite(likelihood)] = np.nan
    return {"integral": integral, "likelihood": likelihood, "normalised": likelihood / top, "display": display,
            "scale": np.float64(scale), "maximum": np.float64(top)}


def cap_mean(values: np.ndarray, grid: SphereGrid, direction: Sequence[float], lo: float, hi: float = 1.0) -> float:
    """Area-weighted mean of a map over the cells x with lo <= x . direction <= hi."""
    d = np.asarray(direction, float)
    cos = (grid.points @ (d / np.linalg.norm(d))).reshape(grid.shape)
    mask = (cos >= lo) & (cos <= hi)
    return float(np.sum(values[mask] * grid.areas[mask]) / np.sum(grid.areas[mask]))


def _view_axes(azimuth: float, elevation: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(towards the viewer, screen right, screen up) unit vectors of a view."""
    az, el = np.radians(azimuth), np.radians(elevation)
    d = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    right = np.cross([0.0, 0.0, 1.0], d)
    right /= np.linalg.norm(right)
    return d, right, np.cross(d, right)


def sphere_image(values: np.ndarray, grid: SphereGrid, view: tuple[float, float], cmap: object,
                 resolution: int = 120) -> np.ndarray:
    """RGBA picture of the visible hemisphere: colour = cmap(value) (values in 0..1), Lambert shading."""
    from scipy.interpolate import RegularGridInterpolator

    d, right, up = _view_axes(*view)
    u = np.linspace(-1, 1, resolution)
    uu, vv = np.meshgrid(u, -u)  # row 0 is the top of the picture
    inside = uu**2 + vv**2 <= 1.0
    w = np.sqrt(np.clip(1.0 - uu**2 - vv**2, 0.0, None))
    p = uu[..., None] * right + vv[..., None] * up + w[..., None] * d
    lat = np.arcsin(np.clip(p[..., 2], -1, 1))
    lon = np.arctan2(p[..., 1], p[..., 0])
    # periodic in longitude: pad one column on each side
    lon_pad = np.concatenate([[grid.lon[-1] - 2 * np.pi], grid.lon, [grid.lon[0] + 2 * np.pi]])
    val_pad = np.concatenate([values[:, -1:], values, values[:, :1]], axis=1)
    interp = RegularGridInterpolator((grid.lat, lon_pad), val_pad, bounds_error=False, fill_value=None)
    val = np.clip(interp(np.stack([lat, lon], axis=-1)), 0.0, 1.0)
    rgba = np.asarray(cmap(val), dtype=float)
    light = np.array([-0.4, 0.5, 0.77])  # screen coordinates (right, up, towards viewer)
    light /= np.linalg.norm(light)
    shade = 0.6 + 0.4 * np.clip(uu * light[0] + vv * light[1] + w * light[2], 0.0, 1.0)
    rgba[..., :3] *= shade[..., None]
    rgba[..., 3] = inside.astype(float)
    return rgba


def _primitive_points(prim: object, n: int = 14) -> np.ndarray:
    """Points on a primitive's surface (object frame) for its outline."""
    from scipy.spatial.transform import Rotation

    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    if prim.type == "box":
        sx, sy, sz = prim.size[:3]
        local = np.array([[a, b, c] for a in (-sx, sx) for b in (-sy, sy) for c in (-sz, sz)])
    elif prim.type in ("cylinder", "capsule"):
        r, h = prim.size[0], prim.size[1]
        ring = np.column_stack([r * np.cos(t), r * np.sin(t)])
        local = np.vstack([np.column_stack([ring, np.full(n, z)]) for z in (-h, h)])
        if prim.type == "capsule":
            sph = np.array([[r * np.cos(a) * np.cos(b), r * np.cos(a) * np.sin(b), r * np.sin(a)]
                            for a in np.linspace(-np.pi / 2, np.pi / 2, 7) for b in t])
            local = np.vstack([local, sph + [0, 0, h], sph - [0, 0, h]])
    elif prim.type == "sphere":
        r = prim.size[0]
        local = np.array([[r * np.cos(a) * np.cos(b), r * np.cos(a) * np.sin(b), r * np.sin(a)]
                          for a in np.linspace(-np.pi / 2, np.pi / 2, 9) for b in t])
    else:  # an ellipsoid or mesh: its bounding box is outline enough
        s = np.asarray(prim.size[:3], float) if len(prim.size) >= 3 else np.full(3, prim.size[0])
        local = np.array([[a, b, c] for a in (-s[0], s[0]) for b in (-s[1], s[1]) for c in (-s[2], s[2])])
    w, x, y, z = prim.quat
    return local @ Rotation.from_quat([x, y, z, w]).as_matrix().T + np.asarray(prim.pos)


def object_outline(obj: ObjectInstance, view: tuple[float, float], radius: float = 0.62
                   ) -> list[tuple[np.ndarray, float]]:
    """Per primitive: its projected convex outline (K, 2) in sphere units and depth; farthest first."""
    from scipy.spatial import ConvexHull, QhullError

    d, right, up = _view_axes(*view)
    prims = [p for p in obj.primitives if p.collide]
    pts = [_primitive_points(p) for p in prims]
    centre = 0.0  # the object frame's origin is the bounding-box centre: npos's sphere centre
    scale = radius / max(np.max(np.linalg.norm(np.vstack(pts) - centre, axis=1)), 1e-9)
    out = []
    for p in pts:
        xy = np.column_stack([p @ right, p @ up]) * scale
        try:
            hull = xy[ConvexHull(xy).vertices]
        except (QhullError, ValueError):  # a degenerate (flat) projection: keep the points as a polygon
            hull = xy
        out.append((hull, float(np.mean(p @ d))))
    return sorted(out, key=lambda h: h[1])


def plot_fig11(display: np.ndarray, p_obcl: np.ndarray, grid: SphereGrid, hand: str, tasks: Sequence[str],
               objects: dict[str, ObjectInstance], path: str, classes: Sequence[str] = OBJECT_CLASSES) -> None:
    """Fig. 11 for one hand: rows tasks, columns classes; each cell two opposite views of the shaded sphere.

    `display` holds the maps on the shared logarithmic colour scale of `normalise_maps`.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon

    cmap = plt.get_cmap("inferno")
    n_t, n_c = len(tasks), len(classes)
    fig, axes = plt.subplots(n_t, 2 * n_c, figsize=(2.0 * 2 * n_c + 0.8, 2.1 * n_t + 0.9), squeeze=False,
                             gridspec_kw={"wspace": 0.02, "hspace": 0.18})
    for i, task in enumerate(tasks):
        for j, cls in enumerate(classes):
            for k, view in enumerate(VIEWS):
                ax = axes[i, 2 * j + k]
                ax.set_axis_off()
                ax.set_xlim(-1.05, 1.05)
                ax.set_ylim(-1.05, 1.05)
                ax.set_aspect("equal")
                values = display[i, j]
                if not np.all(np.isfinite(values)):
                    ax.add_patch(Circle((0, 0), 1.0, fc="0.92", ec="0.6", lw=0.6))
                    ax.text(0, 0, "skipped", ha="center", va="center", fontsize=8, c="0.4")
                    continue
                ax.imshow(sphere_image(values, grid, view, cmap), extent=(-1, 1, -1, 1), interpolation="bilinear")
                ax.add_patch(Circle((0, 0), 1.0, fc="none", ec="0.35", lw=0.6))
                for hull, _ in object_outline(objects[cls], view):
                    ax.add_patch(Polygon(hull, closed=True, fc=(1, 1, 1, 0.22), ec=(0.55, 0.95, 1.0, 0.95), lw=0.8))
                if k == 0:
                    ax.text(1.05, -1.12, f"p(obcl|T)={p_obcl[i, j]:.2f}", ha="center", va="top", fontsize=7.5,
                            c="0.2")
                if i == 0:
                    ax.set_title(f"{cls}\n{'front-above' if k == 0 else 'back-below'}", fontsize=8.5)
            if j == 0:
                axes[i, 0].text(-1.25, 0, task.replace("_", " "), rotation=90, ha="right", va="center",
                                fontsize=10)
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, 1))
    cax = fig.add_axes((0.93, 0.2, 0.012, 0.6))
    bar = fig.colorbar(sm, cax=cax, label=f"L / its {DISPLAY_PERCENTILE:g}th percentile over all tasks and "
                                          "classes (log scale, brighter clipped)")
    ticks = [10.0 ** -k for k in np.arange(0.0, DISPLAY_DECADES + 1e-9, 0.5)]
    bar.set_ticks([1.0 + np.log10(t) / DISPLAY_DECADES for t in ticks], labels=[f"{t:.2g}" for t in ticks])
    fig.suptitle(f"Fig. 11 (ours), {hand} hand: p(npos, obcl | task) on the unit sphere around the object "
                 "(light = likely approach direction; outline = the object, same view)", x=0.01, ha="left",
                 fontsize=10.5)
    fig.subplots_adjust(left=0.04, right=0.92, top=0.91, bottom=0.03)
    fig.savefig(path, dpi=100)
    plt.close(fig)
