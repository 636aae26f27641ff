"""Offscreen rendering of MuJoCo scenes to RGB arrays / PNG files (MUJOCO_GL=egl or osmesa)."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET

import mujoco  # the GL backend was chosen in taskgrasp_skill/__init__.py
import numpy as np


def render(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    lookat: tuple[float, float, float],
    distance: float,
    azimuth: float = 135.0,
    elevation: float = -25.0,
    width: int = 480,
    height: int = 400,
    show_sites: bool = False,
) -> np.ndarray:
    """An RGB image (H, W, 3) of the scene from a free camera orbiting `lookat`."""
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = lookat
    cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
    opt = mujoco.MjvOption()
    opt.sitegroup[3] = int(show_sites)
    with mujoco.Renderer(model, height, width) as renderer:
        renderer.update_scene(data, camera=cam, scene_option=opt)
        return renderer.render().copy()


def save_png(image: np.ndarray, path: str) -> None:
    """Write an RGB array as PNG (atomically: a half-written picture never replaces a good one)."""
    import matplotlib.image

    tmp = f"{path}.tmp.png"
    matplotlib.image.imsave(tmp, image)
    os.replace(tmp, path)


def add_studio(root: ET.Element, floor_z: float | None) -> ET.Element:
    """Give an MJCF tree a soft sky, lights and (unless floor_z is None) a checker floor; returns its worldbody."""
    asset = ET.SubElement(root, "asset")
    ET.SubElement(asset, "texture", name="sky", type="skybox", builtin="gradient", rgb1="0.92 0.94 0.97",
                  rgb2="0.62 0.68 0.76", width="256", height="256")
    ET.SubElement(asset, "texture", name="grid", type="2d", builtin="checker", rgb1="0.86 0.86 0.86",
                  rgb2="0.78 0.78 0.78", width="256", height="256")
    ET.SubElement(asset, "material", name="floor", texture="grid", texrepeat="12 12", reflectance="0.05")
    visual = root.find("visual")
    if visual is None:
        visual = ET.SubElement(root, "visual")
    ET.SubElement(visual, "headlight", ambient="0.35 0.35 0.35", diffuse="0.55 0.55 0.55", specular="0.1 0.1 0.1")
    ET.SubElement(visual, "quality", shadowsize="2048")
    world = root.find("worldbody")
    if world is None:
        world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", pos="0.3 -0.3 1.2", dir="-0.3 0.3 -1", diffuse="0.5 0.5 0.5", castshadow="true")
    if floor_z is not None:
        ET.SubElement(world, "geom", name="floor", type="plane", size="2 2 0.1", pos=f"0 0 {floor_z}",
                      material="floor", contype="0", conaffinity="0")
    return world
