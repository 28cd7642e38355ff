"""Undistortion of a perception and of an image onto the pinhole grid: the limit case (no
distortion), the analytic mapping of the division model, an image rendered through the model
and moved back, and the generator's distorted renders against its pinhole ones."""

import copy

import numpy as np
import pytest

from meshtwin.camera import CameraIntrinsics, distort_division, undistort_division
from meshtwin.data import read_scenario
from meshtwin.parallel import ClusterConfig
from meshtwin.perception.base import Instance, PerceptionResult
from meshtwin.perception.oracle import oracle_perception
from meshtwin.perception.undistort import undistort_image, undistort_perception
from meshtwin.sample_twin import sample_perception
from meshtwin.synth.generate import generate_scenario
from meshtwin.synth.scenario import scenario_from_dict
from tests.conftest import TINY

K = CameraIntrinsics.from_fov(96, 54, 110.0)
#: A strong barrel distortion, so that every edge pixel moves by several pixels.
C = -0.1


def _scene(u):
    """An analytic scene, seen by the ideal camera at column ``u`` [px] (any real number, also
    beyond the image): three vertical bands of ids 1-3 whose edges lie near the image's sides,
    where the lens moves them most, and a depth that grows with ``u``."""
    ids = np.select([u < 12, u < 84], [1, 2], 3).astype(np.int32)
    return ids, (10.0 + u / 10.0).astype(np.float32)


def _ideal_scene():
    """The scene in the pinhole image, shape (54, 96)."""
    return _scene(np.mgrid[0:54, 0:96][1] + 0.5)


def _render_distorted():
    """What a lens with coefficient C records of the scene: distorted pixel (u, v) sees the ray
    of the ideal point undistort_division((u, v)) (which a barrel lens takes beyond the ideal
    image near its edges)."""
    v, u = np.mgrid[0:54, 0:96] + 0.5
    ideal = undistort_division(np.stack([u, v], -1), K, C)
    return _scene(ideal[..., 0])


def _result(ids, depth):
    inst = tuple(Instance(k, "building", 1.0, (0.0, 0.0, 1.0, 1.0)) for k in np.unique(ids) if k)
    return PerceptionResult(depth, ids, inst)


def test_no_distortion_returns_the_perception_and_the_image_themselves():
    ids, depth = _ideal_scene()
    per = _result(ids, depth)
    assert undistort_perception(per, K, 0.0) is per
    img = np.zeros((54, 96, 3), np.uint8)
    assert undistort_image(img, K, 0.0) is img


def test_a_distorted_render_is_moved_back_onto_the_pinhole_grid():
    ids, depth = _ideal_scene()
    d_ids, d_depth = _render_distorted()
    # the distortion moves the band edges by pixels: the distorted image differs
    assert np.mean(d_ids != ids) > 0.05 and np.abs(d_depth - depth).max() > 0.5
    back = undistort_perception(_result(d_ids, d_depth), K, C)
    assert np.mean(back.instance_id == ids) > 0.98
    assert np.isfinite(back.depth_m).all()  # a barrel lens sees all the pinhole camera sees
    # depth is moved with its pixel, not blended: the nearest distorted pixel centre lies
    # within half a pixel of the exact position, a column's depth step is 0.1 m, and the
    # distortion stretches a pixel by at most 1.3 here
    np.testing.assert_allclose(back.depth_m, depth, atol=0.1 * 0.5 * 1.3 * np.sqrt(2))


def test_the_principal_point_stays_and_the_boxes_follow_the_masks():
    d_ids, d_depth = _render_distorted()
    back = undistort_perception(_result(d_ids, d_depth), K, C)
    assert back.instance_id[27, 48] == d_ids[27, 48]
    for inst in back.instances:
        rows, cols = np.nonzero(back.instance_id == inst.instance_id)
        assert inst.box_xyxy_px == (cols.min(), rows.min(), cols.max() + 1.0, rows.max() + 1.0)


def test_an_image_is_moved_like_the_ids():
    d_ids, d_depth = _render_distorted()
    rgb = np.repeat(d_ids[..., None].astype(np.uint8) * 40, 3, axis=-1)
    out = undistort_image(rgb, K, C)
    back = undistort_perception(_result(d_ids, d_depth), K, C)
    assert out.dtype == np.uint8 and out.shape == rgb.shape
    np.testing.assert_array_equal(out[..., 0], back.instance_id.astype(np.uint8) * 40)
    # the mapping is the model's inverse: an ideal pixel centre samples its distorted position
    uv = distort_division(np.array([[90.5, 50.5]]), K, C)[0]
    assert out[50, 90, 0] == rgb[int(uv[1]), int(uv[0]), 0]


def test_bad_inputs_name_what_was_wrong():
    ids, depth = _ideal_scene()
    with pytest.raises(ValueError, match="finite"):
        undistort_perception(_result(ids, depth), K, float("nan"))
    with pytest.raises(ValueError, match="camera's is"):
        undistort_perception(_result(ids[:10], depth[:10]), K, C)
    with pytest.raises(ValueError, match="camera's is"):
        undistort_image(np.zeros((5, 5, 3)), K, C)


#: The tiny street at a small size, once with a strong lens distortion and once without.
LENS = copy.deepcopy(TINY) | {"num_samples": 2, "image": {"width_px": 128, "height_px": 72}}


@pytest.fixture(scope="module")
def lens_pair(tmp_path_factory):
    roots = {}
    for name, errors in (("pinhole", {}), ("lens", {"lens_distortion": C})):
        root = tmp_path_factory.mktemp(name) / name
        spec = copy.deepcopy(LENS) | ({"errors": errors} if errors else {})
        generate_scenario(scenario_from_dict(spec), root, cluster=ClusterConfig(workers=1))
        roots[name] = read_scenario(root)
    return roots


def test_the_generators_lens_is_undone_by_a_site_with_its_coefficient(lens_pair):
    import dataclasses

    pinhole, lens = lens_pair["pinhole"], lens_pair["lens"]
    assert lens.site.camera_lens_distortion == 0.0  # the nominal site does not know the lens
    shape = (72, 128)
    for row in range(2):
        ideal = oracle_perception(pinhole.sidecar_paths[row], shape).instance_id
        raw = oracle_perception(lens.sidecar_paths[row], shape).instance_id
        told = dataclasses.replace(
            lens, site=dataclasses.replace(lens.site, camera_lens_distortion=C)
        )
        fixed = sample_perception(told, row, "oracle").instance_id
        before, after = np.mean(raw == ideal), np.mean(fixed == ideal)
        assert before < 0.97 and after > 0.97 and after > before + 0.02
