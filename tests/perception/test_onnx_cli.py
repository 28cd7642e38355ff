"""``meshtwin build --image`` with the onnx backend, on stub ONNX graphs."""

import json

import numpy as np
from PIL import Image

from meshtwin.cli import main
from meshtwin.data.site import Site, save_site
from meshtwin.gps import enu_to_latlon

from .onnx_graphs import (
    constant_model,
    disparity_from_range,
    raycast,
    street_camera,
    to_letterbox_cxcywh,
    yolo_output0,
)

A, B = -0.21 / 37, 1 / 37


def test_build_a_twin_from_one_photo(tmp_path, capsys):
    cam = street_camera(96, 54)
    car = ("box", (6.0, -1.5, 0.0), (10.5, 1.5, 1.6))
    rng, hit = raycast(cam, [car])
    depth = constant_model(
        tmp_path / "depth.onnx",
        {"image": (1, 3, 54, 96)},
        {"depth": disparity_from_range(rng, cam, A, B)[None]},
    )
    rows, cols = np.nonzero(hit == 1)
    box = [cols.min() - 2, rows.min() - 2, cols.max() + 3, rows.max() + 3]
    out0 = yolo_output0([to_letterbox_cxcywh(box, 64 / 96, (0, 14))], [2], [0.9])
    det = constant_model(tmp_path / "yolo.onnx", {"images": (1, 3, 64, 64)}, {"output0": out0})
    site = Site(
        name="photo",
        bs_latitude_deg=33.4,
        bs_longitude_deg=-111.9,
        bs_height_m=6.0,
        bs_heading_deg=90.0,
        image_width_px=96,
        image_height_px=54,
        hfov_deg=110.0,
        camera_tilt_deg=10.0,
    )
    site_file = save_site(site, tmp_path / "site.json")
    img = tmp_path / "photo.png"
    Image.fromarray(np.full((54, 96, 3), 120, np.uint8)).save(img)
    lat, lon, _ = enu_to_latlon(np.array([8.0, 0.0]), 33.4, -111.9)  # on the car's roof
    out = tmp_path / "twin"
    argv = [
        "build",
        "--image",
        str(img),
        "--ue-gps",
        f"{float(lat)},{float(lon)}",
        "--site",
        str(site_file),
        "--depth-model",
        str(depth),
        "--detector",
        str(det),
        "--out",
        str(out),
    ]
    assert main(argv) == 0, capsys.readouterr().err
    d = json.loads((out / "twin.json").read_text())
    assert d["info"]["perception"] == "onnx"
    (obj,) = [o for o in d["objects"] if not o["ue_body"]]
    assert obj["class"] == "car" and obj["is_ue"] and d["ue"]["seen"]
    assert sum(o["ue_body"] for o in d["objects"]) == 1  # the UE's car below its antenna
    # wrong model: the detector file given as the depth model
    argv[argv.index("--depth-model") + 1] = str(det)
    assert main(argv) == 2
    assert "yolo.onnx" in capsys.readouterr().err
    # no depth model at all
    i = argv.index("--depth-model")
    assert main(argv[:i] + argv[i + 2 :]) == 2
    assert "--depth-model" in capsys.readouterr().err
