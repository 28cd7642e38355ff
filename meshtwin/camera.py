"""Pinhole camera and base-station frames.

Frames (all right-handed, metres; see ``docs/conventions.md``):

* **world**: local East-North-Up, origin on the ground below the BS.
* **BS**: origin at the BS array centre; x = boresight (horizontal), y = left of the boresight,
  z = up. Azimuth alpha = atan2(y, x) is counter-clockwise seen from above, so +alpha is on the
  left of the image.
* **camera**: OpenCV convention; x = image right, y = image down, z = optical axis.

Pixel coordinates (u, v) are continuous, with (0, 0) the top-left corner of the image: the centre
of the pixel in row i and column j is (u, v) = (j + 0.5, i + 0.5).

A heading is a compass bearing of the boresight: degrees clockwise from north (0 = north,
90 = east). Down-tilt is positive when the camera looks below the horizon; roll is positive when
the camera turns clockwise about its optical axis as seen from behind it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.constants import CAMERA_HFOV_DEG, IMAGE_HEIGHT_PX, IMAGE_WIDTH_PX

__all__ = [
    "BSPose",
    "Camera",
    "CameraIntrinsics",
    "CameraPose",
    "azimuth_deg",
    "camera_to_pixel",
    "depth_to_points",
    "distort_division",
    "elevation_deg",
    "in_image",
    "pixel_centres",
    "pixel_to_ray",
    "rotation_bs_to_world",
    "rotation_camera_to_bs",
    "undistort_division",
]


def _as_points(points: ArrayLike, name: str) -> NDArray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 0 or p.shape[-1] != 3:
        raise ValueError(f"{name}: expected shape (..., 3), got {np.shape(points)}")
    return p


def _finite_scalar(value: float, name: str) -> float:
    v = float(value)
    if not np.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return v


# --- Intrinsics ---------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics without distortion.

    Attributes
    ----------
    width_px, height_px : int
        Image size [px].
    fx_px, fy_px : float
        Focal lengths [px].
    cx_px, cy_px : float
        Principal point [px], in the continuous pixel coordinates of the module docstring.
    """

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float

    def __post_init__(self) -> None:
        if int(self.width_px) <= 0 or int(self.height_px) <= 0:
            raise ValueError(
                f"CameraIntrinsics: image size must be positive, got "
                f"{self.width_px} x {self.height_px} px"
            )
        for name in ("fx_px", "fy_px"):
            v = _finite_scalar(getattr(self, name), f"CameraIntrinsics.{name}")
            if v <= 0:
                raise ValueError(f"CameraIntrinsics.{name} must be positive, got {v}")
        for name in ("cx_px", "cy_px"):
            _finite_scalar(getattr(self, name), f"CameraIntrinsics.{name}")

    @classmethod
    def from_fov(
        cls,
        width_px: int = IMAGE_WIDTH_PX,
        height_px: int = IMAGE_HEIGHT_PX,
        hfov_deg: float = CAMERA_HFOV_DEG,
    ) -> CameraIntrinsics:
        """Square-pixel intrinsics from the horizontal field of view, principal point centred.

        Parameters
        ----------
        width_px, height_px : int
            Image size [px].
        hfov_deg : float
            Horizontal field of view [deg], in (0, 180).
        """
        hfov = _finite_scalar(hfov_deg, "hfov_deg")
        if not 0.0 < hfov < 180.0:
            raise ValueError(f"hfov_deg must lie in (0, 180) degrees, got {hfov}")
        if int(width_px) <= 0 or int(height_px) <= 0:
            raise ValueError(f"image size must be positive, got {width_px} x {height_px} px")
        f = (width_px / 2.0) / np.tan(np.radians(hfov) / 2.0)
        return cls(int(width_px), int(height_px), f, f, width_px / 2.0, height_px / 2.0)

    @property
    def matrix(self) -> NDArray:
        """The 3 x 3 calibration matrix K."""
        return np.array(
            [[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]]
        )

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view [deg] (for a centred principal point)."""
        return float(np.degrees(2.0 * np.arctan(self.width_px / 2.0 / self.fx_px)))

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view [deg] (for a centred principal point)."""
        return float(np.degrees(2.0 * np.arctan(self.height_px / 2.0 / self.fy_px)))


def pixel_centres(
    intrinsics: CameraIntrinsics, rows: slice = slice(None), cols: slice = slice(None)
) -> NDArray:
    """Continuous coordinates of every pixel centre, or of those of a window of the image.

    Parameters
    ----------
    intrinsics : CameraIntrinsics
    rows, cols : slice
        The window (default: the whole image); ``pixel_centres(k, rs, cs)`` equals
        ``pixel_centres(k)[rs, cs]`` without forming the whole grid.

    Returns
    -------
    ndarray, shape (height_px, width_px, 2), or the window's (h, w, 2)
        ``[i, j] = (j + 0.5, i + 0.5)``, i.e. (u, v) [px].
    """
    v = np.arange(intrinsics.height_px, dtype=np.float64)[rows] + 0.5
    u = np.arange(intrinsics.width_px, dtype=np.float64)[cols] + 0.5
    return np.stack(np.broadcast_arrays(u[None, :], v[:, None]), axis=-1)


def _normalised(
    uv_px: ArrayLike, intrinsics: CameraIntrinsics, what: str
) -> tuple[NDArray, NDArray]:
    """Pixel coordinates (..., 2) [px] -> image coordinates (x, y), each (...), normalised by
    the focal length about the principal point; ``what`` names the caller's argument."""
    uv = np.asarray(uv_px, dtype=np.float64)
    if uv.ndim == 0 or uv.shape[-1] != 2:
        raise ValueError(f"{what}: expected shape (..., 2), got {np.shape(uv_px)}")
    x = (uv[..., 0] - intrinsics.cx_px) / intrinsics.fx_px
    y = (uv[..., 1] - intrinsics.cy_px) / intrinsics.fy_px
    return x, y


def _pixels(x: NDArray, y: NDArray, intrinsics: CameraIntrinsics) -> NDArray:
    return np.stack(
        [x * intrinsics.fx_px + intrinsics.cx_px, y * intrinsics.fy_px + intrinsics.cy_px], -1
    )


def pixel_to_ray(uv_px: ArrayLike, intrinsics: CameraIntrinsics) -> NDArray:
    """Unit viewing rays in the camera frame through pixel coordinates.

    Parameters
    ----------
    uv_px : array_like, shape (..., 2)
        Continuous pixel coordinates (u, v) [px].
    intrinsics : CameraIntrinsics

    Returns
    -------
    ndarray, shape (..., 3)
        Unit direction vectors (x right, y down, z forward); z > 0.
    """
    x, y = _normalised(uv_px, intrinsics, "pixel_to_ray(uv_px)")
    d = np.stack([x, y, np.ones_like(x)], axis=-1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def depth_to_points(
    depth_m: ArrayLike, intrinsics: CameraIntrinsics, kind: str = "range"
) -> NDArray:
    """Back-project a depth image into camera-frame 3-D points.

    Parameters
    ----------
    depth_m : array_like, shape (height_px, width_px)
        Depth per pixel [m]; non-finite or non-positive values give NaN points.
    intrinsics : CameraIntrinsics
    kind : {"range", "z"}
        ``"range"``: distance from the camera centre along the viewing ray (what a ray caster or
        the synthetic sidecars give). ``"z"``: planar depth along the optical axis (what most
        monocular metric models give).

    Returns
    -------
    ndarray, shape (height_px, width_px, 3)
        Points in the camera frame [m].
    """
    depth = np.asarray(depth_m, dtype=np.float64)
    expected = (intrinsics.height_px, intrinsics.width_px)
    if depth.shape != expected:
        raise ValueError(
            f"depth_to_points(depth_m): expected shape {expected} (height, width), "
            f"got {depth.shape}"
        )
    return pixels_to_points(pixel_centres(intrinsics), depth, intrinsics, kind)


def pixels_to_points(
    uv_px: ArrayLike, depth_m: ArrayLike, intrinsics: CameraIntrinsics, kind: str = "range"
) -> NDArray:
    """Back-project pixels with their depths into camera-frame 3-D points.

    Parameters
    ----------
    uv_px : array_like, shape (..., 2)
        Continuous pixel coordinates (u, v) [px].
    depth_m : array_like, shape (...)
        Depth of each pixel [m]; non-finite or non-positive values give NaN points.
    intrinsics : CameraIntrinsics
    kind : {"range", "z"}
        As in :func:`depth_to_points`.

    Returns
    -------
    ndarray, shape (..., 3)
        Points in the camera frame [m].
    """
    if kind not in ("range", "z"):
        raise ValueError(f"kind (of the depth): expected 'range' or 'z', got {kind!r}")
    depth = np.asarray(depth_m, dtype=np.float64)
    rays = pixel_to_ray(uv_px, intrinsics)
    if rays.shape[:-1] != depth.shape:
        raise ValueError(
            f"pixels_to_points: {rays.shape[:-1]} pixels but depths of shape {depth.shape}"
        )
    scale = depth if kind == "range" else depth / rays[..., 2]
    scale = np.where(np.isfinite(depth) & (depth > 0), scale, np.nan)
    return rays * scale[..., None]


def camera_to_pixel(points_cam: ArrayLike, intrinsics: CameraIntrinsics) -> tuple[NDArray, NDArray]:
    """Project camera-frame points to pixel coordinates.

    Parameters
    ----------
    points_cam : array_like, shape (..., 3)
        Points in the camera frame [m].
    intrinsics : CameraIntrinsics

    Returns
    -------
    uv_px : ndarray, shape (..., 2)
        Continuous pixel coordinates; NaN for points not in front of the camera.
    in_front : ndarray of bool, shape (...)
        True where the point has z > 0.
    """
    p = _as_points(points_cam, "camera_to_pixel(points_cam)")
    z = p[..., 2]
    in_front = z > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        u = intrinsics.fx_px * p[..., 0] / z + intrinsics.cx_px
        v = intrinsics.fy_px * p[..., 1] / z + intrinsics.cy_px
    uv = np.stack([u, v], axis=-1)
    uv[~in_front] = np.nan
    return uv, in_front


def in_image(uv_px: ArrayLike, intrinsics: CameraIntrinsics) -> NDArray:
    """True where continuous pixel coordinates fall inside the image. Shape (...)."""
    uv = np.asarray(uv_px, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return (
            (uv[..., 0] >= 0)
            & (uv[..., 0] < intrinsics.width_px)
            & (uv[..., 1] >= 0)
            & (uv[..., 1] < intrinsics.height_px)
        )


# --- Lens distortion ---------------------------------------------------------------------------


def undistort_division(
    uv_px: ArrayLike, intrinsics: CameraIntrinsics, coefficient: float
) -> NDArray:
    """Ideal (pinhole) pixel coordinates of distorted ones, by the one-parameter division model.

    With image coordinates normalised by the focal length about the principal point, a
    distorted point x_d at radius r_d is the image of the ideal point
    x_u = x_d / (1 + coefficient r_d^2) (Fitzgibbon, "Simultaneous linear estimation of
    multiple view geometry and lens distortion", CVPR 2001). A negative coefficient is a barrel
    distortion (the image's edges are pulled towards its centre); 0 is the pinhole camera.

    Parameters
    ----------
    uv_px : array_like, shape (..., 2)
        Distorted pixel coordinates (u, v) [px].
    intrinsics : CameraIntrinsics
    coefficient : float
        The model's coefficient (dimensionless).

    Returns
    -------
    ndarray, shape (..., 2)
        Ideal pixel coordinates [px].
    """
    x, y = _normalised(uv_px, intrinsics, "undistort_division(uv_px)")
    scale = 1.0 / (1.0 + float(coefficient) * (x * x + y * y))
    return _pixels(x * scale, y * scale, intrinsics)


def distort_division(uv_px: ArrayLike, intrinsics: CameraIntrinsics, coefficient: float) -> NDArray:
    """The inverse of :func:`undistort_division`: where the image of an ideal point lands.

    Solves r_u = r_d / (1 + c r_d^2) for the distorted radius r_d (the root that tends to r_u
    as c -> 0); NaN where no real root exists (beyond the distortion's fold, c r_u^2 > 1/4).

    Parameters
    ----------
    uv_px : array_like, shape (..., 2)
        Ideal (pinhole) pixel coordinates [px].
    intrinsics : CameraIntrinsics
    coefficient : float

    Returns
    -------
    ndarray, shape (..., 2)
        Distorted pixel coordinates [px].
    """
    x, y = _normalised(uv_px, intrinsics, "distort_division(uv_px)")
    c = float(coefficient)
    r2 = x * x + y * y
    with np.errstate(invalid="ignore", divide="ignore"):
        disc = 1.0 - 4.0 * c * r2
        # r_d / r_u = (1 - sqrt(disc)) / (2 c r_u^2) = 2 / (1 + sqrt(disc)): 1 at c = 0
        ratio = 2.0 / (1.0 + np.sqrt(disc))
    return _pixels(x * ratio, y * ratio, intrinsics)


# --- Rotations ----------------------------------------------------------------------------------


def rotation_bs_to_world(heading_deg: float) -> NDArray:
    """Rotation from the BS frame to ENU for a boresight compass bearing.

    Returns
    -------
    ndarray, shape (3, 3)
        Columns are the BS axes (boresight, left, up) expressed in ENU.
    """
    h = np.radians(_finite_scalar(heading_deg, "heading_deg"))
    boresight = np.array([np.sin(h), np.cos(h), 0.0])
    left = np.array([-np.cos(h), np.sin(h), 0.0])
    return np.stack([boresight, left, np.array([0.0, 0.0, 1.0])], axis=1)


def rotation_camera_to_bs(tilt_deg: float = 0.0, roll_deg: float = 0.0) -> NDArray:
    """Rotation from the camera frame to the BS frame.

    Parameters
    ----------
    tilt_deg : float
        Down-tilt of the optical axis below the horizontal [deg].
    roll_deg : float
        Roll about the optical axis [deg], clockwise seen from behind the camera.

    Returns
    -------
    ndarray, shape (3, 3)
        Columns are the camera axes (right, down, forward) expressed in the BS frame.
    """
    t = np.radians(_finite_scalar(tilt_deg, "tilt_deg"))
    r = np.radians(_finite_scalar(roll_deg, "roll_deg"))
    right = np.array([0.0, -1.0, 0.0])
    forward = np.array([np.cos(t), 0.0, -np.sin(t)])
    down = np.cross(forward, right)
    base = np.stack([right, down, forward], axis=1)
    roll = np.array([[np.cos(r), -np.sin(r), 0.0], [np.sin(r), np.cos(r), 0.0], [0.0, 0.0, 1.0]])
    return base @ roll


def azimuth_deg(points_bs: ArrayLike) -> NDArray:
    """Azimuth of BS-frame points from the boresight [deg], counter-clockwise, in (-180, 180].

    Parameters
    ----------
    points_bs : array_like, shape (..., 3)
    """
    p = _as_points(points_bs, "azimuth_deg(points_bs)")
    return np.degrees(np.arctan2(p[..., 1], p[..., 0]))


def elevation_deg(points_bs: ArrayLike) -> NDArray:
    """Elevation of BS-frame points above the horizontal plane [deg], in [-90, 90]. Shape (...)."""
    p = _as_points(points_bs, "elevation_deg(points_bs)")
    return np.degrees(np.arctan2(p[..., 2], np.hypot(p[..., 0], p[..., 1])))


# --- Poses --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class BSPose:
    """Pose of the base station's array in the world frame.

    Attributes
    ----------
    position_m : ndarray, shape (3,)
        Array centre in ENU [m]; typically (0, 0, height).
    heading_deg : float
        Compass bearing of the boresight [deg], clockwise from north.
    """

    position_m: NDArray
    heading_deg: float

    def __post_init__(self) -> None:
        pos = np.asarray(self.position_m, dtype=np.float64)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise ValueError(
                f"BSPose.position_m: expected 3 finite ENU coordinates [m], got {self.position_m!r}"
            )
        object.__setattr__(self, "position_m", pos)
        object.__setattr__(
            self, "heading_deg", _finite_scalar(self.heading_deg, "BSPose.heading_deg")
        )

    @property
    def rotation(self) -> NDArray:
        """BS -> world rotation, shape (3, 3)."""
        return rotation_bs_to_world(self.heading_deg)

    def world_to_bs(self, points_world: ArrayLike) -> NDArray:
        """ENU points (..., 3) [m] -> BS-frame points (..., 3) [m]."""
        p = _as_points(points_world, "BSPose.world_to_bs(points_world)")
        return (p - self.position_m) @ self.rotation

    def bs_to_world(self, points_bs: ArrayLike) -> NDArray:
        """BS-frame points (..., 3) [m] -> ENU points (..., 3) [m]."""
        p = _as_points(points_bs, "BSPose.bs_to_world(points_bs)")
        return p @ self.rotation.T + self.position_m

    def azimuth_deg(self, points_world: ArrayLike) -> NDArray:
        """Azimuth from the boresight [deg] of ENU points (..., 3); counter-clockwise."""
        return azimuth_deg(self.world_to_bs(points_world))


@dataclasses.dataclass(frozen=True)
class CameraPose:
    """Pose of the camera in the world frame.

    Attributes
    ----------
    position_m : ndarray, shape (3,)
        Camera centre in ENU [m].
    heading_deg : float
        Compass bearing of the optical axis' horizontal projection [deg], clockwise from north.
    tilt_deg : float
        Down-tilt [deg], positive below the horizon.
    roll_deg : float
        Roll [deg], clockwise about the optical axis seen from behind the camera.
    """

    position_m: NDArray
    heading_deg: float
    tilt_deg: float = 0.0
    roll_deg: float = 0.0

    def __post_init__(self) -> None:
        pos = np.asarray(self.position_m, dtype=np.float64)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise ValueError(
                f"CameraPose.position_m: expected 3 finite ENU coordinates [m], "
                f"got {self.position_m!r}"
            )
        object.__setattr__(self, "position_m", pos)
        for name in ("heading_deg", "tilt_deg", "roll_deg"):
            object.__setattr__(
                self, name, _finite_scalar(getattr(self, name), f"CameraPose.{name}")
            )
        if not -90.0 <= self.tilt_deg <= 90.0:
            raise ValueError(f"CameraPose.tilt_deg must lie in [-90, 90], got {self.tilt_deg}")

    @property
    def rotation(self) -> NDArray:
        """Camera -> world rotation, shape (3, 3): columns are (right, down, forward) in ENU."""
        return rotation_bs_to_world(self.heading_deg) @ rotation_camera_to_bs(
            self.tilt_deg, self.roll_deg
        )


@dataclasses.dataclass(frozen=True)
class Camera:
    """A posed pinhole camera.

    Attributes
    ----------
    intrinsics : CameraIntrinsics
    pose : CameraPose
    """

    intrinsics: CameraIntrinsics
    pose: CameraPose

    @classmethod
    def on_bs(
        cls,
        bs: BSPose,
        intrinsics: CameraIntrinsics | None = None,
        tilt_deg: float = 0.0,
        roll_deg: float = 0.0,
        offset_bs_m: ArrayLike = (0.0, 0.0, 0.0),
        yaw_deg: float = 0.0,
    ) -> Camera:
        """A camera on the BS, mounted at ``offset_bs_m`` in the BS frame, its optical axis
        turned by ``yaw_deg`` against the boresight (counter-clockwise seen from above, like an
        azimuth; 0: the camera shares the boresight)."""
        offset = _as_points(offset_bs_m, "Camera.on_bs(offset_bs_m)")
        heading = bs.heading_deg - _finite_scalar(yaw_deg, "yaw_deg")
        pose = CameraPose(bs.bs_to_world(offset), heading, tilt_deg, roll_deg)
        return cls(intrinsics or CameraIntrinsics.from_fov(), pose)

    def world_to_camera(self, points_world: ArrayLike) -> NDArray:
        """ENU points (..., 3) [m] -> camera-frame points (..., 3) [m]."""
        p = _as_points(points_world, "Camera.world_to_camera(points_world)")
        return (p - self.pose.position_m) @ self.pose.rotation

    def camera_to_world(self, points_cam: ArrayLike) -> NDArray:
        """Camera-frame points (..., 3) [m] -> ENU points (..., 3) [m]."""
        p = _as_points(points_cam, "Camera.camera_to_world(points_cam)")
        return p @ self.pose.rotation.T + self.pose.position_m

    def project(self, points_world: ArrayLike) -> tuple[NDArray, NDArray]:
        """Project ENU points (..., 3) to pixel coordinates (..., 2) and an in-front mask (...)."""
        return camera_to_pixel(self.world_to_camera(points_world), self.intrinsics)

    def moves_right(self, point_m: ArrayLike, step_m: ArrayLike) -> bool:
        """Whether a step from an ENU point (3,) [m] by ``step_m`` (3,) [m] moves its image to the
        right (growing u); False when either end is not in front of the camera."""
        p = np.asarray(point_m, dtype=np.float64)
        uv, front = self.project(np.stack([p, p + np.asarray(step_m, dtype=np.float64)]))
        return bool(np.all(front)) and bool(uv[1, 0] > uv[0, 0])

    def pixel_to_world_ray(self, uv_px: ArrayLike) -> NDArray:
        """Unit ray directions in ENU (..., 3) through pixel coordinates (..., 2)."""
        return pixel_to_ray(uv_px, self.intrinsics) @ self.pose.rotation.T

    def depth_to_world(self, depth_m: ArrayLike, kind: str = "range") -> NDArray:
        """Back-project a depth image (H, W) [m] to ENU points (H, W, 3) [m]; NaN where invalid."""
        return self.camera_to_world(depth_to_points(depth_m, self.intrinsics, kind))
