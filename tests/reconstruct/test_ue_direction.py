"""The UE's direction from its car's image extent (meshtwin.reconstruct.ue_direction)."""

import numpy as np
import pytest

from meshtwin.reconstruct.ue_direction import (
    azimuth_extent,
    box_azimuth_extent,
    centre_azimuth,
    hidden_azimuth_ends,
)
from meshtwin.reconstruct.ue_identify import ue_on_camera_ray

CAR_L, CAR_W = 4.4, 1.8
NORTH = np.array([0.0, 1.0])


def _visible_box_points(centre_xy, axis, length, width, eye, n_per_m2=400, seed=0):
    """Points on the vertical faces of a box (0.25-1.5 m high) that face ``eye``, uniform per
    area (so the far end holds fewer points per degree, as in an image)."""
    rng = np.random.default_rng(seed)
    u = np.asarray(axis, float) / np.linalg.norm(axis)
    w = np.array([-u[1], u[0]])
    out = []
    for normal, half_span, along, offset in (
        (w, length / 2, u, width / 2),
        (-w, length / 2, u, width / 2),
        (u, width / 2, w, length / 2),
        (-u, width / 2, w, length / 2),
    ):
        face_centre = np.asarray(centre_xy) + normal * offset
        if np.dot(normal, eye[:2] - face_centre) <= 0:
            continue
        n = int(n_per_m2 * 2 * half_span * 1.25)
        t = rng.uniform(-half_span, half_span, n)
        z = rng.uniform(0.25, 1.5, n)
        xy = face_centre + t[:, None] * along
        out.append(np.column_stack([xy, z]))
    return np.vstack(out)


def test_box_extent_is_the_extreme_corners():
    """Side-on, the ends are the near corners, at atan(half length / near range); obliquely,
    the brute-force extreme of the box's outline."""
    lo, hi = box_azimuth_extent(0.0, 10.0, NORTH, 4.0, 2.0)
    assert hi == pytest.approx(np.arctan(2.0 / 9.0)) and lo == pytest.approx(-hi)
    phi = np.radians(-47.0)
    c = 9.0 * np.array([np.cos(phi), np.sin(phi)])
    pts = _visible_box_points(c, NORTH, CAR_L, CAR_W, np.zeros(3), n_per_m2=4000)
    az = np.arctan2(pts[:, 1], pts[:, 0])
    lo, hi = box_azimuth_extent(phi, 9.0, NORTH, CAR_L, CAR_W)
    assert lo == pytest.approx(az.min(), abs=2e-3) and hi == pytest.approx(az.max(), abs=2e-3)


@pytest.mark.parametrize("az_deg", [-52.0, -40.0, -10.0, 0.0, 20.0, 38.0])
@pytest.mark.parametrize("range_m", [6.0, 12.0, 30.0])
def test_the_middle_is_recovered_from_both_ends_or_the_one_seen_end(az_deg, range_m):
    phi = np.radians(az_deg)
    lo, hi = box_azimuth_extent(phi, range_m, NORTH, CAR_L, CAR_W)
    for hidden, seen in (
        ((False, False), (lo, hi)),
        ((True, False), (lo + 0.05, hi)),  # the low end cut: the view stops short of it
        ((False, True), (lo, hi - 0.05)),
    ):
        got = centre_azimuth(seen, range_m, NORTH, CAR_L, CAR_W, hidden)
        assert got == pytest.approx(phi, abs=1e-6), hidden


def test_the_extent_middle_is_kept_where_no_box_can_be_solved():
    ends = (np.radians(10.0), np.radians(20.0))
    mid = np.radians(15.0)
    assert centre_azimuth(ends, 10.0, NORTH, CAR_L, CAR_W, (True, True)) == pytest.approx(mid)
    assert centre_azimuth(ends, 1.0, NORTH, CAR_L, CAR_W) == pytest.approx(mid)  # inside its reach


@pytest.mark.parametrize("column_deg", [0.17, 1.7])  # 960 px and 64 px across 110 deg
def test_extent_ends_do_not_depend_on_the_point_density(column_deg):
    """Pixel columns of a car: many rows at its near end, few at its far end, and a stray
    pixel several columns away; the ends are the outermost columns of the car."""
    col = np.radians(column_deg)
    cols = np.arange(np.radians(10.0), np.radians(30.0) + col / 2, col)
    rows = np.where(cols < np.radians(20.0), 40, 2)  # rows per column
    a = np.concatenate([np.repeat(cols, rows), [np.radians(45.0), np.nan]])
    lo, hi = azimuth_extent(a, col)
    assert lo == pytest.approx(cols[0]) and hi == pytest.approx(cols[-1])
    assert np.percentile(a[np.isfinite(a)], 99) < cols[-1] - col / 2  # a percentile cuts it
    single = np.radians([1.0])
    assert azimuth_extent(single, col) == pytest.approx((single[0], single[0]))


@pytest.mark.parametrize("az_deg", [-50.0, -40.0, 30.0])
def test_the_ue_ray_goes_through_the_cars_middle_not_its_extents(az_deg):
    """An obliquely seen car: the middle of its extent leans towards the boresight (east here)
    by more than half a degree; with its size and axis the ray meets its middle."""
    eye = np.zeros(3)
    phi = np.radians(az_deg)
    centre = 8.0 * np.array([np.cos(phi), np.sin(phi)])
    pts = _visible_box_points(centre, NORTH, CAR_L, CAR_W, eye)
    fix = np.array([centre[0] + 0.3, centre[1] - 0.2, 1.6])  # the GPS fix errs by decimetres

    def err_deg(p):
        return np.degrees(np.arctan2(p[1], p[0]) - phi)

    plain = ue_on_camera_ray(pts, fix, eye)
    assert abs(err_deg(plain)) > 0.4
    assert np.sign(err_deg(plain)) == -np.sign(az_deg)  # towards the boresight
    prior = {"car_size_m": (CAR_L, CAR_W), "car_axis": NORTH, "column_rad": np.radians(0.17)}
    fixed = ue_on_camera_ray(pts, fix, eye, **prior)
    assert abs(err_deg(fixed)) < min(0.25, abs(err_deg(plain)) / 4)
    exact = ue_on_camera_ray(pts, [*centre, 1.6], eye, **prior)
    assert abs(err_deg(exact)) < 0.03  # the range right: only the sampling's error is left
    with pytest.raises(ValueError, match="column_rad"):
        ue_on_camera_ray(pts, fix, eye, car_size_m=(CAR_L, CAR_W), car_axis=NORTH)
    assert np.hypot(*fixed[:2]) == pytest.approx(np.hypot(*fix[:2]))
    assert fixed[2] == 1.6


@pytest.mark.parametrize("heading_deg", [0.0, 90.0, 205.0])
def test_azimuths_grow_towards_the_image_left(heading_deg):
    from meshtwin.data.site import Site

    site = Site(
        "t",
        33.42,
        -111.93,
        bs_height_m=5.0,
        bs_heading_deg=heading_deg,
        image_width_px=64,
        image_height_px=36,
        hfov_deg=110.0,
    )
    bs = site.bs
    ahead = bs.position_m + 10.0 * bs.rotation[:, 0]
    ahead[2] = 1.6
    assert hidden_azimuth_ends(site.camera, ahead, True, False) == (False, True)
    assert hidden_azimuth_ends(site.camera, ahead, False, True) == (True, False)
    assert hidden_azimuth_ends(site.camera, ahead, True, True) == (True, True)


def test_the_twins_ue_direction_is_the_true_ues_on_generated_samples(tiny_ds):
    """End to end on generated samples: the completed twin's UE antenna lies in the direction
    of the generator's true UE antenna (its sidecar's ``ue_position_m``), within the camera's
    angular resolution (a wrong frame, sign or car would miss by degrees)."""
    from meshtwin.benchmark.conditions import _sidecar
    from meshtwin.reconstruct.meshing import MeshingConfig
    from meshtwin.workflows import twin_for_sample

    meshing = MeshingConfig(completion="amodal", ue_body=True, ue_from_image=True)
    bs = tiny_ds.site.bs
    checked = 0
    for row in range(len(tiny_ds)):
        twin = twin_for_sample(tiny_ds, row, "oracle", meshing=meshing)
        if not twin.ue_seen:
            continue
        truth = np.asarray(_sidecar(tiny_ds, row)["ue_position_m"], dtype=np.float64)
        got, want = bs.azimuth_deg(np.stack([twin.ue_position_m, truth]))
        # a pixel column of the 240 px, 110 deg camera is 0.46 deg; two columns of slack
        assert abs(got - want) < 1.0, (row, got, want)
        checked += 1
    assert checked >= 2  # the tiny scenario's UE is in view in most samples
