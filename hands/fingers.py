"""Builders shared by the hand models: phalanx chains, knuckles and preshapes by joint name."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from taskgrasp_skill.hands.spec import IDENTITY_QUAT, Coupling, Geom, HandSpec, Joint, Link, Preshape, Quat, Site, Vec3

# Phalanx links put their joint at the link origin and their bone along local +x; flexion about local -y
# turns +x towards local +z, which every hand aligns with the side the finger closes towards.
FLEX_AXIS: Vec3 = (0.0, -1.0, 0.0)


def phalanx_chain(
    prefix: str,
    parent: str,
    pos: Vec3,
    quat: Quat,
    names: Sequence[str],
    lengths: Sequence[float],
    radii: Sequence[float],
    ranges: Sequence[tuple[float, float]],
    rgba: tuple[float, float, float, float],
    axis: Vec3 = FLEX_AXIS,
    mass: float = 0.015,
) -> tuple[list[Link], Site]:
    """Links of one finger: a flexion joint per phalanx, a capsule per bone; returns links and the tip site."""
    links: list[Link] = []
    link_pos, link_quat, link_parent = pos, quat, parent
    for name, length, radius, rng in zip(names, lengths, radii, ranges):
        link_name = f"{prefix}_{name}"
        geom = Geom(
            name=f"{link_name}_geom",
            type="capsule",
            size=(radius,),
            fromto=(0.0, 0.0, 0.0, length, 0.0, 0.0),
            rgba=rgba,
            mass=mass,
        )
        links.append(Link(link_name, link_parent, link_pos, link_quat, Joint(f"{link_name}_joint", axis, rng), (geom,)))
        link_pos, link_quat, link_parent = (length, 0.0, 0.0), IDENTITY_QUAT, link_name
    # The fingertip site sits on the pad side of the distal capsule's end, where contacts happen.
    tip = Site(f"{prefix}_tip", link_parent, (lengths[-1], 0.0, 0.5 * radii[-1]))
    return links, tip


def by_name(spec_joints: Sequence[Joint], values: Mapping[str, float], default: float = 0.0) -> tuple[float, ...]:
    """A posture vector in joint order from a {joint name or name prefix: angle} mapping, clipped to limits."""
    out = []
    for j in spec_joints:
        v = default
        for key, val in values.items():
            if j.name == key or j.name.startswith(key):
                v = val
        out.append(float(min(max(v, j.range[0]), j.range[1])))
    return tuple(out)


def make_preshape(spec: HandSpec, name: str, open_: Mapping[str, float], closed: Mapping[str, float]) -> Preshape:
    """A preshape from joint-name mappings (later keys win; unmentioned joints stay at 0 within limits)."""
    ind = spec.independent_joints
    return Preshape(name, by_name(ind, open_), by_name(ind, closed))


def finish(spec: HandSpec, preshapes: Sequence[tuple[str, Mapping[str, float], Mapping[str, float]]]) -> HandSpec:
    """Return `spec` with its preshapes filled in (they need the joint order, known only once built)."""
    from dataclasses import replace

    return replace(spec, preshapes=tuple(make_preshape(spec, n, o, c) for n, o, c in preshapes))


__all__ = ["phalanx_chain", "by_name", "make_preshape", "finish", "FLEX_AXIS", "Coupling", "Site"]
