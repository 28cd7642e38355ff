"""The meshing kernels' windowed shortcuts against plain whole-image references: pixel windows,
back-projection of chosen pixels, the per-instance points, the depth window, the winding test."""

import numpy as np
import pytest
import trimesh

from meshtwin.camera import CameraIntrinsics, depth_to_points, pixel_centres, pixels_to_points
from meshtwin.perception.base import Instance, PerceptionResult
from meshtwin.reconstruct.build import object_points
from meshtwin.reconstruct.meshing import _crop, _depth_window, _directed_edges_unique, validate_mesh

K = CameraIntrinsics.from_fov(40, 30, 90)


def _reference_crop(mask, pad=1):
    rows, cols = np.nonzero(mask)
    r0, r1 = max(rows.min() - pad, 0), min(rows.max() + pad + 1, mask.shape[0])
    c0, c1 = max(cols.min() - pad, 0), min(cols.max() + pad + 1, mask.shape[1])
    return slice(r0, r1), slice(c0, c1)


def _random_scene(seed):
    rng = np.random.default_rng(seed)
    h, w = K.height_px, K.width_px
    r0, c0 = rng.integers(0, h - 1), rng.integers(0, w - 1)  # touches the borders at times
    r1, c1 = rng.integers(r0 + 1, h + 1), rng.integers(c0 + 1, w + 1)
    mask = np.zeros((h, w), dtype=bool)
    mask[r0:r1, c0:c1] = rng.random((r1 - r0, c1 - c0)) < 0.7
    range_m = rng.uniform(1.0, 50.0, (h, w))
    range_m[rng.random((h, w)) < 0.2] = np.nan
    range_m[rng.random((h, w)) < 0.05] = -1.0
    return mask, range_m


def test_pixel_centres_of_a_window_are_the_whole_grid_sliced():
    full = pixel_centres(K)
    for rs, cs in [(slice(3, 9), slice(0, 40)), (slice(0, 1), slice(39, 40)), (slice(None),) * 2]:
        np.testing.assert_array_equal(pixel_centres(K, rs, cs), full[rs, cs])


@pytest.mark.parametrize("kind", ["range", "z"])
def test_back_projecting_chosen_pixels_equals_the_whole_image(kind):
    depth = np.random.default_rng(1).uniform(0.5, 30.0, (K.height_px, K.width_px))
    depth[5, 7], depth[6, 8] = np.nan, 0.0
    full = depth_to_points(depth, K, kind)
    rows, cols = np.array([0, 5, 6, 29, 12]), np.array([0, 7, 8, 39, 20])
    uv = np.stack([cols + 0.5, rows + 0.5], axis=-1)
    got = pixels_to_points(uv, depth[rows, cols], K, kind)
    np.testing.assert_array_equal(got, full[rows, cols])
    with pytest.raises(ValueError, match="pixels but depths"):
        pixels_to_points(uv, depth[:2, 0], K, kind)


def test_object_points_equal_a_whole_image_reference(make_twin):
    from meshtwin.camera import Camera

    twin = make_twin()
    camera: Camera = twin.camera
    k = camera.intrinsics
    rng = np.random.default_rng(2)
    ids = rng.integers(0, 4, (k.height_px, k.width_px)).astype(np.int32)
    depth = rng.uniform(1.0, 40.0, ids.shape).astype(np.float32)
    depth[rng.random(ids.shape) < 0.1] = np.nan
    box = (0.0, 0.0, 1.0, 1.0)
    instances = tuple(Instance(i, "car", 0.9, box) for i in (1, 2, 3, 7))  # 7: no pixels
    per = PerceptionResult(depth, ids, instances)
    got = object_points(per, camera)
    pts = camera.depth_to_world(per.depth_m)
    ok = np.all(np.isfinite(pts), axis=-1)
    for inst in instances:
        want = pts[(ids == inst.instance_id) & ok]
        assert got[inst.instance_id].shape == want.shape
        np.testing.assert_allclose(got[inst.instance_id], want, rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", range(40))
def test_the_depth_window_equals_cropping_the_whole_image(seed):
    mask, range_m = _random_scene(seed)
    good = mask & np.isfinite(range_m) & (range_m > 0)
    assert _crop(mask) == _reference_crop(mask)
    got = _depth_window(mask, range_m)
    if not good.any():
        assert got is None
        return
    rs, cs, sub = got
    assert (rs, cs) == _reference_crop(good)
    np.testing.assert_array_equal(sub, good[rs, cs])


def test_no_mask_pixel_with_depth_gives_no_window():
    mask, range_m = _random_scene(0)
    assert _depth_window(np.zeros_like(mask), range_m) is None
    assert _depth_window(mask, np.full_like(range_m, np.nan)) is None


def test_the_winding_shortcut_agrees_with_trimesh():
    box = trimesh.creation.box((2.0, 1.0, 1.5))
    faces = np.asarray(box.faces, dtype=np.int64)
    assert _directed_edges_unique(faces) and box.is_winding_consistent
    flipped = faces.copy()
    flipped[3] = flipped[3, ::-1]
    assert not _directed_edges_unique(flipped)
    assert not trimesh.Trimesh(box.vertices, flipped, process=False).is_winding_consistent
    # validate_mesh still repairs what the shortcut cannot vouch for
    v, f = validate_mesh(box.vertices, flipped, "flipped box")
    assert trimesh.Trimesh(v, f, process=False).is_winding_consistent
