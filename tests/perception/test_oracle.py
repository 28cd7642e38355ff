"""The oracle backend: ground truth in, clear errors for missing or mismatched sidecars."""

import numpy as np
import pytest

from meshtwin.perception.base import PerceptionError
from meshtwin.perception.oracle import oracle_perception


def test_oracle_reads_the_sidecars(tiny_ds):
    per = oracle_perception(tiny_ds.sidecar_paths[0], (135, 240))
    assert per.backend == "oracle" and per.depth_kind == "range"
    assert {i.class_name for i in per.instances} >= {"building", "car"}
    assert np.all(per.instance_id[~np.isfinite(per.depth_m)] == 0)  # sky has no instance


def test_missing_and_mismatched_sidecars(tiny_ds, tmp_path):
    with pytest.raises(PerceptionError, match="needs the ground-truth sidecars"):
        oracle_perception(tmp_path / "nothing")
    (tmp_path / "half").mkdir()
    (tmp_path / "half" / "sample.json").write_text("{}")
    with pytest.raises(PerceptionError, match=r"missing ground-truth files \['images.npz'\]"):
        oracle_perception(tmp_path / "half")
    with pytest.raises(PerceptionError, match="are 240x135 px, the camera image is 960x540 px"):
        oracle_perception(tiny_ds.sidecar_paths[0], (540, 960))
