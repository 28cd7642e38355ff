"""Camera renders of a synthetic sample: RGB, range depth, instance and class images.

Primary rays go through the pixel centres of :class:`meshtwin.camera.Camera` (so the stored depth
back-projects exactly through the same camera model) and are cast with Mitsuba against the same
meshes that the radio ray tracer sees. Shading is computed here in NumPy: class albedo with
per-instance colour variation and procedural texture (value noise, facade windows), a sun with
hard shadows (a second ray cast) and sky light by day; street lamps, lit windows and sensor noise
at night.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from meshtwin import _rt
from meshtwin.camera import Camera, pixel_centres, undistort_division
from meshtwin.classes import CLASS_COLOURS, CLASS_IDS

__all__ = ["RenderOutput", "SurfaceTable", "render_sample", "surface_table"]


@dataclasses.dataclass(frozen=True)
class SurfaceTable:
    """Per-object render attributes, indexed like the RT scene's object list.

    Attributes
    ----------
    class_id : ndarray, shape (num_objects,), uint8
    instance_id : ndarray, shape (num_objects,), int32
    albedo : ndarray, shape (num_objects, 3)
        Linear RGB albedo in [0, 1].
    glass : ndarray of bool, shape (num_objects,)
    facade : ndarray of bool, shape (num_objects,)
        Buildings that get a window pattern.
    """

    class_id: NDArray
    instance_id: NDArray
    albedo: NDArray
    glass: NDArray
    facade: NDArray


@dataclasses.dataclass(frozen=True)
class RenderOutput:
    """One camera frame.

    Attributes
    ----------
    rgb : ndarray, shape (H, W, 3), uint8
    range_m : ndarray, shape (H, W), float32
        Distance from the camera centre along the pixel's ray [m]; ``inf`` where no surface.
    instance_id : ndarray, shape (H, W), int32
        0 where no object.
    class_id : ndarray, shape (H, W), uint8
        0 ("none") where no object.
    """

    rgb: NDArray
    range_m: NDArray
    instance_id: NDArray
    class_id: NDArray


def _hash3(ix: NDArray, iy: NDArray, iz: NDArray) -> NDArray:
    """A deterministic pseudo-random value in [0, 1) per integer lattice point."""
    h = (ix * 73856093) ^ (iy * 19349663) ^ (iz * 83492791)
    h = (h ^ (h >> 13)) * 1274126177
    return ((h ^ (h >> 16)) & 0xFFFF).astype(np.float64) / 65536.0


def _noise(points: NDArray, cell_m: float) -> NDArray:
    q = np.floor(points / cell_m).astype(np.int64)
    return _hash3(q[:, 0], q[:, 1], q[:, 2])


def _sky(directions: NDArray, night: bool) -> NDArray:
    up = np.clip(directions[:, 2], 0.0, 1.0)[:, None]
    if night:
        return np.array([0.015, 0.018, 0.035]) * (1 - up) + np.array([0.005, 0.006, 0.02]) * up
    return np.array([0.78, 0.84, 0.93]) * (1 - up) + np.array([0.30, 0.50, 0.85]) * up


def render_sample(
    rts: _rt.RTScene,
    surfaces: SurfaceTable,
    camera: Camera,
    lighting: str,
    lamps_m: NDArray,
    seed: int,
    sun_azimuth_deg: float = 135.0,
    sun_elevation_deg: float = 45.0,
    lens_distortion: float = 0.0,
) -> RenderOutput:
    """Render the RT scene as the camera sees it.

    Parameters
    ----------
    rts : RTScene
        The scene, with the dynamic objects already in place.
    surfaces : SurfaceTable
        Attributes of the scene's objects.
    camera : Camera
    lighting : {"day", "night"}
    lamps_m : ndarray, shape (num_lamps, 3)
        Street-lamp positions in ENU [m] (night).
    seed : int
        Seed of the sensor noise.
    sun_azimuth_deg, sun_elevation_deg : float
        Sun direction: compass bearing and elevation [deg].
    lens_distortion : float
        Coefficient of the lens's radial distortion (division model,
        :func:`meshtwin.camera.undistort_division`; 0: a pinhole camera): pixel (u, v) sees
        the world through the ideal pixel that the model maps it to, and its depth is the
        range along that ray.
    """
    if lighting not in ("day", "night"):
        raise ValueError(f"lighting must be 'day' or 'night', got {lighting!r}")
    night = lighting == "night"
    k = camera.intrinsics
    h, w = k.height_px, k.width_px
    uv = pixel_centres(k)
    if lens_distortion:
        uv = undistort_division(uv, k, lens_distortion)
    dirs = camera.pixel_to_world_ray(uv).reshape(-1, 3)
    origin = camera.pose.position_m
    dist, obj, normal = _rt.ray_cast(rts, origin, dirs)
    hit = obj >= 0
    colour = _sky(dirs, night)

    p = origin + dirs[hit] * dist[hit, None]
    n = normal[hit]
    n = np.where((np.sum(n * dirs[hit], axis=1) > 0)[:, None], -n, n)  # face the camera
    o = obj[hit]
    albedo = surfaces.albedo[o] * (0.82 + 0.22 * _noise(p, 0.6)[:, None])
    albedo *= (0.93 + 0.1 * _noise(p, 0.07))[:, None]

    # facade windows: a grid on vertical building faces (tangent axis along the wall)
    tangent = np.cross(n, [0.0, 0.0, 1.0])
    along = np.sum(p * tangent, axis=1)
    is_wall = surfaces.facade[o] & (np.abs(n[:, 2]) < 0.3)
    win = is_wall & (np.mod(p[:, 2], 3.2) > 1.0) & (np.mod(p[:, 2], 3.2) < 2.4)
    win &= np.mod(along, 2.8) > 0.7
    window_cell = np.stack([np.floor(along / 2.8), np.floor(p[:, 2] / 3.2), o], axis=1)
    lit = _hash3(*window_cell.astype(np.int64).T) < (0.45 if night else 0.0)
    albedo[win] = np.array([0.10, 0.12, 0.16])

    glass = surfaces.glass[o] | win
    sky_reflection = _sky(dirs[hit] - 2 * np.sum(dirs[hit] * n, axis=1)[:, None] * n, night)
    if night:
        light = np.full((o.size, 1), 0.035)
        for lamp in np.asarray(lamps_m).reshape(-1, 3):
            to_lamp = lamp - p
            r2 = np.maximum(np.sum(to_lamp**2, axis=1), 0.25)
            cos = np.clip(np.sum(n * to_lamp, axis=1) / np.sqrt(r2), 0.0, 1.0)
            light[:, 0] += 25.0 * cos / r2
        shaded = albedo * light * np.array([1.0, 0.85, 0.6])
        shaded[lit] = np.array([0.9, 0.7, 0.35])
    else:
        az, el = np.radians(sun_azimuth_deg), np.radians(sun_elevation_deg)
        sun = np.array([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])
        cos = np.clip(n @ sun, 0.0, 1.0)
        lit_by_sun = cos > 0
        shadow_dist, _, _ = _rt.ray_cast(
            rts,
            p[lit_by_sun] + n[lit_by_sun] * 0.02,
            np.broadcast_to(sun, (int(lit_by_sun.sum()), 3)),
        )
        visible = np.zeros(o.size, dtype=bool)
        visible[lit_by_sun] = ~np.isfinite(shadow_dist)
        light = 0.35 + 0.9 * cos * visible
        shaded = albedo * light[:, None]
    shaded = np.where(glass[:, None], 0.5 * shaded + 0.5 * sky_reflection, shaded)
    colour[hit] = shaded

    rng = np.random.default_rng(seed)
    colour = colour + rng.normal(0.0, 0.025 if night else 0.006, colour.shape)
    rgb = (np.clip(colour, 0.0, 1.0) ** (1 / 2.2) * 255.0 + 0.5).astype(np.uint8)

    range_m = np.where(hit, dist, np.inf).astype(np.float32)
    inst = np.zeros(h * w, dtype=np.int32)
    cls = np.zeros(h * w, dtype=np.uint8)
    inst[hit] = surfaces.instance_id[o]
    cls[hit] = surfaces.class_id[o]
    return RenderOutput(
        rgb.reshape(h, w, 3), range_m.reshape(h, w), inst.reshape(h, w), cls.reshape(h, w)
    )


def surface_table(objects, rng_seed: int) -> SurfaceTable:
    """The render attributes of a scene's objects: class and instance ids, an albedo drawn per
    object from its class colour (seeded by ``rng_seed``), and the glass and facade flags."""
    rng = np.random.default_rng(rng_seed)
    albedo = []
    for o in objects:
        base = np.array(CLASS_COLOURS[o.class_name])
        if o.class_name in ("car", "van", "bus", "truck"):
            base = np.clip(base * rng.uniform(0.4, 1.3, 3), 0.03, 0.95)
            if rng.random() < 0.35:  # white, grey and black cars
                base = np.full(3, rng.choice([0.08, 0.45, 0.85]))
        elif o.material == "glass":
            base = np.array([0.25, 0.33, 0.40])
        elif o.material == "brick":
            base = np.array([0.55, 0.27, 0.18])
        elif o.material == "wood" and o.class_name == "tree":
            base = np.array([0.30, 0.20, 0.12])
        elif o.material == "marble":
            base = np.array([0.80, 0.78, 0.74])
        albedo.append(np.clip(base * rng.uniform(0.9, 1.1), 0, 1))
    return SurfaceTable(
        class_id=np.array([CLASS_IDS[o.class_name] for o in objects], dtype=np.uint8),
        instance_id=np.array([o.instance_id for o in objects], dtype=np.int32),
        albedo=np.array(albedo),
        glass=np.array([o.material == "glass" for o in objects]),
        facade=np.array([o.class_name == "building" and o.material != "glass" for o in objects]),
    )
