"""A catalogue of hostile inputs: each case is an input, the command given it, and the words its
one-line error must contain (``meshtwin COMMAND: FILE or OPTION: reason``, exit 2, no traceback).

Every case also checks that nothing was lost or half-written: no file under the test's folder is
changed, added or removed (the inputs included), and ``--out`` is not created. The inputs are
copies of the session's tiny dataset (3 samples) and of one twin built from it, damaged one way
each; no case reaches the ray tracer.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from meshtwin.cli import main
from tests.conftest import TINY

LATIN1 = "caf\xe9".encode("latin-1")  # not UTF-8


@dataclass(frozen=True)
class Inputs:
    """The pristine inputs every case copies from."""

    scenario: Path
    dataset: Path
    twin: Path


@dataclass(frozen=True)
class Case:
    """One hostile input: ``make(tmp, inputs) -> argv`` (without ``--out``), and the words of
    the error (``{tmp}`` in a word is the case's folder)."""

    id: str
    command: str
    make: Callable[[Path, Inputs], list[str]]
    needles: tuple[str, ...]


@pytest.fixture(scope="module")
def inputs(tiny_file, tiny_dataset, tmp_path_factory) -> Inputs:
    twin = tmp_path_factory.mktemp("catalogue") / "twin"
    assert main(["build", str(tiny_dataset), "--index", "1", "--out", str(twin)]) == 0
    return Inputs(Path(tiny_file), Path(tiny_dataset), twin)


# --- input makers -------------------------------------------------------------------------------


def _dataset(tmp: Path, src: Inputs, change: Callable[[Path], None] | None = None) -> Path:
    ds = tmp / "ds"
    shutil.copytree(src.dataset, ds)
    if change is not None:
        change(ds)
    return ds


def _twin(tmp: Path, src: Inputs, change: Callable[[Path], None]) -> Path:
    twin = tmp / "twin"
    shutil.copytree(src.twin, twin)
    change(twin)
    return twin


def _scenario(tmp: Path, data: bytes | str | object) -> Path:
    path = tmp / "scenario.json"
    if isinstance(data, bytes):
        path.write_bytes(data)
    elif isinstance(data, str):
        path.write_text(data)
    else:
        path.write_text(json.dumps(data))
    return path


def _edit_json(path: Path, edit: Callable[[object], object]) -> None:
    path.write_text(json.dumps(edit(json.loads(path.read_text()))))


def _replace_with_dir(path: Path) -> None:
    path.unlink()
    path.mkdir()


def _truncate(path: Path, keep: int = 100) -> None:
    path.write_bytes(path.read_bytes()[:keep])


def _csv(ds: Path) -> Path:
    return next(ds.glob("*.csv"))


def _csv_header_only(ds: Path) -> None:
    _csv(ds).write_text(_csv(ds).read_text().splitlines()[0] + "\n")


def _csv_duplicate_column(ds: Path) -> None:
    lines = _csv(ds).read_text().splitlines()
    _csv(ds).write_text("\n".join(f"{line},{line.split(',')[5]}" for line in lines) + "\n")


def _csv_not_utf8(ds: Path) -> None:
    _csv(ds).write_bytes(_csv(ds).read_bytes() + LATIN1 + b"\n")


def _without(key: str) -> Callable[[dict], dict]:
    return lambda d: {k: v for k, v in d.items() if k != key}


def _first_object_without(key: str) -> Callable[[dict], dict]:
    def edit(d):
        d["objects"][0].pop(key)
        return d

    return edit


def _first_mesh(twin: Path) -> Path:
    d = json.loads((twin / "twin.json").read_text())
    return twin / next(o["mesh"]["file"] for o in d["objects"] if o["mesh"] is not None)


def _photo(tmp: Path, content: bytes) -> Path:
    path = tmp / "photo.png"
    path.write_bytes(content)
    return path


def _photo_argv(src: Inputs, photo: Path) -> list[str]:
    site = src.dataset / "site.json"
    return ["build", "--image", str(photo), "--ue-gps", "33.4201,-111.9299", "--site", str(site)]


def _depth_model_argv(tmp: Path, src: Inputs, value: float, kind: str) -> list[str]:
    from PIL import Image

    from meshtwin.data import load_site
    from tests.perception.onnx_graphs import constant_model

    k = load_site(src.dataset / "site.json").camera.intrinsics
    photo = tmp / "photo.png"
    Image.fromarray(np.full((k.height_px, k.width_px, 3), 90, np.uint8)).save(photo)
    model = constant_model(
        tmp / "depth.onnx",
        {"image": (1, 3, 70, 126)},
        {"depth": np.full((1, 70, 126), value, np.float32)},
    )
    argv = _photo_argv(src, photo)
    return [*argv, "--perception", "onnx", "--depth-model", str(model), "--depth-kind", kind]


def _resume(tmp: Path, src: Inputs, *extra: str, change=None) -> list[str]:
    out = _dataset(tmp, src, change)
    return ["synth", str(src.scenario), "--out", str(out), "--workers", "1", *extra]


def _synth(path: Path) -> list[str]:
    return ["synth", str(path), "--workers", "1"]


def _build(ds: Path, index: int = 1) -> list[str]:
    return ["build", str(ds), "--index", str(index)]


def _simulate(twin: Path, *extra: str) -> list[str]:
    return ["simulate", str(twin), *extra]


def _edit_twin(tmp: Path, src: Inputs, edit: Callable[[dict], None]) -> Path:
    """A copy of the twin whose ``twin.json`` ``edit`` changed in place."""

    def change(folder: Path) -> None:
        d = json.loads((folder / "twin.json").read_text())
        edit(d)
        (folder / "twin.json").write_text(json.dumps(d))

    return _twin(tmp, src, change)


def _first_reflector(d: dict) -> dict:
    return next(o for o in d["objects"] if o["reflector"] is not None)["reflector"]


def _set(mapping: dict, key: str, value) -> None:
    mapping[key] = value


def _photo_build(src: Inputs) -> list[str]:
    image = src.dataset / "unit1" / "camera_data" / "image_1.jpg"
    site = src.dataset / "site.json"
    return ["build", "--image", str(image), "--ue-gps", "33.4201,-111.9298", "--site", str(site)]


def _a_folder_of_mine(tmp: Path) -> Path:
    mine = tmp / "mine"
    mine.mkdir()
    (mine / "top.png").write_bytes(b"my own picture")
    (mine / "notes.txt").write_text("mine")
    return mine


def _xml_far_scenario(tmp: Path) -> Path:
    world = {
        "kind": "xml",
        "path": "builtin:simple_street_canyon",
        "lanes_m": [8.0],
        "bs_position_m": [5000.0, -8.0],
    }
    return _scenario(tmp, {**TINY, "ue": {"lanes": [0]}, "world": world})


OTHER_SCENARIO = {**TINY, "name": "other"}

CASES = [
    # --- synth: the scenario file ---------------------------------------------------------------
    Case(
        "scenario-not-utf8",
        "synth",
        lambda t, s: _synth(_scenario(t, json.dumps(TINY).encode()[:-1] + LATIN1 + b"}")),
        ("scenario.json", "not UTF-8"),
    ),
    Case("scenario-is-a-folder", "synth", lambda t, s: _synth(t), ("is a directory",)),
    Case("scenario-missing", "synth", lambda t, s: _synth(t / "nope.json"), ("does not exist",)),
    Case(
        "scenario-not-json",
        "synth",
        lambda t, s: _synth(_scenario(t, "{name: tiny")),
        ("scenario.json", "not valid JSON"),
    ),
    Case(
        "scenario-a-list",
        "synth",
        lambda t, s: _synth(_scenario(t, [TINY])),
        ("scenario.json", "expected"),
    ),
    Case(
        "scenario-empty-file",
        "synth",
        lambda t, s: _synth(_scenario(t, "")),
        ("scenario.json", "not valid JSON"),
    ),
    # --- synth: resuming a folder of another dataset ---------------------------------------------
    Case(
        "resume-other-seed",
        "synth",
        lambda t, s: _resume(t, s, "--seed", "8"),
        ("fingerprint.json", "seed 7 (now 8)"),
    ),
    Case(
        "resume-other-num-samples",
        "synth",
        lambda t, s: _resume(t, s, "--samples", "5"),
        ("fingerprint.json", "num_samples 3 (now 5)"),
    ),
    Case(
        "resume-other-image-size",
        "synth",
        lambda t, s: _resume(t, s, "--width", "320", "--height", "180"),
        ("fingerprint.json", "image.width_px 240 (now 320)", "image.height_px 135 (now 180)"),
    ),
    Case(
        "resume-other-radio",
        "synth",
        lambda t, s: [
            *_synth(_scenario(t, {**TINY, "radio": {**TINY["radio"], "max_depth": 3}})),
            "--out",
            str(_dataset(t, s)),
        ],
        ("fingerprint.json", "radio.max_depth 2 (now 3)"),
    ),
    Case(
        "folder-of-another-scenario",
        "synth",
        lambda t, s: [*_synth(_scenario(t, OTHER_SCENARIO)), "--out", str(_dataset(t, s))],
        ("another dataset's CSV (tiny.csv)", "other.csv"),
    ),
    Case(
        "folder-with-a-foreign-csv",
        "synth",
        lambda t, s: _resume(t, s, change=lambda d: (d / "notes.csv").write_text("a,b\n")),
        ("another dataset's CSV (notes.csv)",),
    ),
    Case(
        "fingerprint-damaged",
        "synth",
        lambda t, s: _resume(t, s, change=lambda d: _truncate(d / "fingerprint.json", 10)),
        ("fingerprint.json", "not valid JSON"),
    ),
    Case(
        "fingerprint-not-utf8",
        "synth",
        lambda t, s: _resume(t, s, change=lambda d: (d / "fingerprint.json").write_bytes(LATIN1)),
        ("fingerprint.json", "not UTF-8"),
    ),
    # --- build: the dataset folder ----------------------------------------------------------------
    Case(
        "csv-not-utf8",
        "build",
        lambda t, s: _build(_dataset(t, s, _csv_not_utf8)),
        ("tiny.csv", "not UTF-8"),
    ),
    Case(
        "csv-header-only",
        "build",
        lambda t, s: _build(_dataset(t, s, _csv_header_only)),
        ("tiny.csv", "no samples"),
    ),
    Case(
        "csv-duplicated-column",
        "build",
        lambda t, s: _build(_dataset(t, s, _csv_duplicate_column)),
        ("tiny.csv", "column 'unit1_beam' appears twice"),
    ),
    Case(
        "csv-is-a-folder",
        "build",
        lambda t, s: _build(_dataset(t, s, lambda d: _replace_with_dir(_csv(d)))),
        ("tiny.csv", "is a directory"),
    ),
    Case(
        "csv-two-of-them",
        "build",
        lambda t, s: _build(_dataset(t, s, lambda d: shutil.copy(_csv(d), d / "copy.csv"))),
        ("expected exactly one *.csv",),
    ),
    Case(
        "csv-missing-column",
        "build",
        lambda t, s: _build(
            _dataset(t, s, lambda d: _csv(d).write_text(_csv(d).read_text().replace("index", "i")))
        ),
        ("tiny.csv", "missing required column"),
    ),
    Case(
        "csv-ragged-row",
        "build",
        lambda t, s: _build(
            _dataset(t, s, lambda d: _csv(d).write_text(_csv(d).read_text() + "4,x\n"))
        ),
        ("tiny.csv", "expected 9 cells"),
    ),
    Case(
        "site-not-utf8",
        "build",
        lambda t, s: _build(_dataset(t, s, lambda d: (d / "site.json").write_bytes(LATIN1))),
        ("site.json", "not UTF-8"),
    ),
    Case(
        "site-is-a-folder",
        "build",
        lambda t, s: _build(_dataset(t, s, lambda d: _replace_with_dir(d / "site.json"))),
        ("site.json", "is a directory"),
    ),
    Case(
        "site-not-json",
        "build",
        lambda t, s: _build(_dataset(t, s, lambda d: _truncate(d / "site.json", 30))),
        ("site.json", "not valid JSON"),
    ),
    Case(
        "images-npz-truncated",
        "build",
        lambda t, s: _build(
            _dataset(t, s, lambda d: _truncate(d / "ground_truth/sample_1/images.npz"))
        ),
        ("sample_1/images.npz", "damaged"),
    ),
    Case(
        "images-npz-not-utf8-garbage",
        "build",
        lambda t, s: _build(
            _dataset(t, s, lambda d: (d / "ground_truth/sample_1/images.npz").write_bytes(LATIN1))
        ),
        ("sample_1/images.npz", "damaged"),
    ),
    Case(
        "sample-json-not-json",
        "build",
        lambda t, s: _build(
            _dataset(t, s, lambda d: _truncate(d / "ground_truth/sample_1/sample.json", 20))
        ),
        ("sample_1/sample.json", "not valid JSON"),
    ),
    Case(
        "image-is-a-folder",
        "build",
        lambda t, s: _build(
            _dataset(t, s, lambda d: _replace_with_dir(d / "unit1/camera_data/image_2.jpg"))
        ),
        ("image_2.jpg", "is a directory"),
    ),
    Case(
        "power-file-not-utf8",
        "build",
        lambda t, s: _build(
            _dataset(
                t, s, lambda d: (d / "unit1/mmWave_data/mmWave_power_1.txt").write_bytes(LATIN1)
            )
        ),
        ("mmWave_power_1.txt", "not UTF-8"),
    ),
    Case(
        "power-file-garbage",
        "build",
        lambda t, s: _build(
            _dataset(t, s, lambda d: (d / "unit1/mmWave_data/mmWave_power_1.txt").write_text("x"))
        ),
        ("mmWave_power_1.txt", "expected numbers"),
    ),
    Case(
        "ue-gps-file-missing",
        "build",
        lambda t, s: _build(
            _dataset(t, s, lambda d: (d / "unit2/GPS_data/GPS_location_2.txt").unlink())
        ),
        ("GPS_location_2.txt", "does not exist"),
    ),
    Case(
        "index-not-in-dataset",
        "build",
        lambda t, s: _build(_dataset(t, s), index=99),
        ("no sample with index 99",),
    ),
    Case(
        "dataset-is-a-file",
        "build",
        lambda t, s: _build(_scenario(t, "{}")),
        ("scenario.json",),
    ),
    # --- build: a single photo and the onnx backend ----------------------------------------------
    Case(
        "photo-not-an-image",
        "build",
        lambda t, s: _photo_argv(s, _photo(t, b"not an image")),
        ("photo.png",),
    ),
    Case(
        "photo-is-a-folder",
        "build",
        lambda t, s: _photo_argv(s, t),
        ("image", "is a directory"),
    ),
    Case(
        "depth-model-all-nan-metric",
        "build",
        lambda t, s: _depth_model_argv(t, s, float("nan"), "metric"),
        ("depth.onnx", "NaN or infinite at every pixel"),
    ),
    Case(
        "depth-model-all-nan-relative",
        "build",
        lambda t, s: _depth_model_argv(t, s, float("nan"), "relative"),
        ("depth.onnx", "NaN or infinite at every pixel"),
    ),
    Case(
        "depth-model-all-zero-metric",
        "build",
        lambda t, s: _depth_model_argv(t, s, 0.0, "metric"),
        ("depth.onnx", "one constant value (0)"),
    ),
    Case(
        "depth-model-constant-relative",
        "build",
        lambda t, s: _depth_model_argv(t, s, 3.0, "relative"),
        ("depth.onnx", "one constant value (3)"),
    ),
    Case(
        "depth-model-not-onnx",
        "build",
        lambda t, s: [
            *_photo_argv(s, s.dataset / "unit1/camera_data/image_1.jpg"),
            "--perception",
            "onnx",
            "--depth-model",
            str(s.dataset / "site.json"),
        ],
        ("site.json",),
    ),
    # --- simulate / view: the twin folder --------------------------------------------------------
    Case(
        "twin-json-a-list",
        "simulate",
        lambda t, s: _simulate(_twin(t, s, lambda w: (w / "twin.json").write_text("[1, 2]"))),
        ("twin.json", "expected a JSON object", "list"),
    ),
    Case(
        "twin-json-without-objects",
        "simulate",
        lambda t, s: _simulate(
            _twin(t, s, lambda w: _edit_json(w / "twin.json", _without("objects")))
        ),
        ("twin.json", "missing key(s) ['objects']"),
    ),
    Case(
        "twin-json-object-without-class",
        "simulate",
        lambda t, s: _simulate(
            _twin(t, s, lambda w: _edit_json(w / "twin.json", _first_object_without("class")))
        ),
        ("twin.json", "not a valid meshtwin-twin/1 file", "class"),
    ),
    Case(
        "twin-json-other-format",
        "simulate",
        lambda t, s: _simulate(
            _twin(t, s, lambda w: _edit_json(w / "twin.json", lambda d: {**d, "format": "x/9"}))
        ),
        ("twin.json", "expected format"),
    ),
    Case(
        "twin-json-not-utf8",
        "simulate",
        lambda t, s: _simulate(_twin(t, s, lambda w: (w / "twin.json").write_bytes(LATIN1))),
        ("twin.json", "not UTF-8"),
    ),
    Case(
        "twin-json-not-json",
        "simulate",
        lambda t, s: _simulate(_twin(t, s, lambda w: _truncate(w / "twin.json", 50))),
        ("twin.json", "not valid JSON"),
    ),
    Case(
        "twin-json-is-a-folder",
        "simulate",
        lambda t, s: _simulate(_twin(t, s, lambda w: _replace_with_dir(w / "twin.json"))),
        ("twin.json", "is a directory"),
    ),
    Case(
        "twin-folder-is-a-file",
        "simulate",
        lambda t, s: _simulate(_scenario(t, "{}")),
        ("scenario.json", "is a file, expected a twin folder"),
    ),
    Case(
        "twin-folder-missing",
        "simulate",
        lambda t, s: _simulate(t / "nothing"),
        ("not a saved twin",),
    ),
    Case(
        "points-npz-truncated",
        "simulate",
        lambda t, s: _simulate(_twin(t, s, lambda w: _truncate(w / "points.npz"))),
        ("points.npz", "damaged"),
    ),
    Case(
        "points-npz-missing",
        "simulate",
        lambda t, s: _simulate(_twin(t, s, lambda w: (w / "points.npz").unlink())),
        ("points.npz", "does not exist"),
    ),
    Case(
        "ply-garbage-point-mode",
        "simulate",
        lambda t, s: _simulate(_twin(t, s, lambda w: _first_mesh(w).write_bytes(b"garbage\x00"))),
        (".ply", "not a readable PLY mesh"),
    ),
    Case(
        "ply-garbage-mesh-mode",
        "simulate",
        lambda t, s: _simulate(
            _twin(t, s, lambda w: _first_mesh(w).write_bytes(b"ply\nformat nonsense\n")),
            "--mode",
            "mesh",
        ),
        (".ply", "not a readable PLY mesh"),
    ),
    Case(
        "ply-truncated",
        "simulate",
        lambda t, s: _simulate(_twin(t, s, lambda w: _truncate(_first_mesh(w), 300))),
        (".ply", "not a readable PLY mesh"),
    ),
    Case(
        "ply-missing",
        "simulate",
        lambda t, s: _simulate(_twin(t, s, lambda w: _first_mesh(w).unlink())),
        (".ply", "does not exist"),
    ),
    Case(
        "view-twin-json-a-list",
        "view",
        lambda t, s: ["view", str(_twin(t, s, lambda w: (w / "twin.json").write_text("[]")))],
        ("twin.json", "expected a JSON object"),
    ),
    # --- adapt / build-site ----------------------------------------------------------------------
    Case(
        "adapt-calibration-zero",
        "adapt",
        lambda t, s: ["adapt", str(s.dataset), "--calibration", "0"],
        ("--calibration", "expected an integer >= 1"),
    ),
    Case(
        "adapt-calibration-negative",
        "adapt",
        lambda t, s: ["adapt", str(s.dataset), "--calibration", "-1"],
        ("--calibration", "expected an integer >= 1"),
    ),
    Case(
        "adapt-calibration-more-than-measured",
        "adapt",
        lambda t, s: ["adapt", str(s.dataset), "--calibration", "50"],
        ("--calibration 50", "3 measured"),
    ),
    Case(
        "adapt-csv-header-only",
        "adapt",
        lambda t, s: ["adapt", str(_dataset(t, s, _csv_header_only)), "--calibration", "1"],
        ("tiny.csv", "no samples"),
    ),
    Case(
        "adapt-epochs-zero",
        "adapt",
        lambda t, s: ["adapt", str(s.dataset), "--epochs", "0"],
        ("--epochs", "expected an integer >= 1"),
    ),
    Case(
        "build-site-csv-duplicated-column",
        "build-site",
        lambda t, s: ["build-site", str(_dataset(t, s, _csv_duplicate_column))],
        ("tiny.csv", "appears twice"),
    ),
    Case(
        "build-site-site-not-utf8",
        "build-site",
        lambda t, s: [
            "build-site",
            str(_dataset(t, s, lambda d: (d / "site.json").write_bytes(LATIN1))),
        ],
        ("site.json", "not UTF-8"),
    ),
    Case(
        "synth-samples-zero",
        "synth",
        lambda t, s: [*_synth(s.scenario), "--samples", "0"],
        ("--samples", "expected an integer >= 1"),
    ),
    # --- options that do not apply are refused, not ignored (issue 34) ----------------------------
    Case(
        "build-ue-gps-with-a-dataset-sample",
        "build",
        lambda t, s: [*_build(s.dataset), "--ue-gps", "40.0,-100.0"],
        ("--ue-gps is the fix of an --image",),
    ),
    Case(
        "build-noise-with-the-oracle",
        "build",
        lambda t, s: [*_build(s.dataset), "--noise", "harsh"],
        ("--noise applies to --perception noisy, not to oracle",),
    ),
    Case(
        "build-seed-with-the-oracle",
        "build",
        lambda t, s: [*_build(s.dataset), "--seed", "3"],
        ("--seed seeds the noisy backend",),
    ),
    Case(
        "build-depth-model-with-the-oracle",
        "build",
        lambda t, s: [*_build(s.dataset), "--depth-model", "m.onnx"],
        ("--depth-model is a model of --perception onnx",),
    ),
    Case(
        "build-detector-with-noisy",
        "build",
        lambda t, s: [*_build(s.dataset), "--perception", "noisy", "--detector", "d.onnx"],
        ("--detector is a model of --perception onnx, not of noisy",),
    ),
    Case(
        "build-segmenter-with-noisy",
        "build",
        lambda t, s: [*_build(s.dataset), "--perception", "noisy", "--segmenter", "a,b"],
        ("--segmenter is a model of --perception onnx",),
    ),
    Case(
        "build-semantic-with-the-oracle",
        "build",
        lambda t, s: [*_build(s.dataset), "--semantic", "s.onnx"],
        ("--semantic is a model of --perception onnx",),
    ),
    Case(
        "build-index-with-a-photo",
        "build",
        lambda t, s: [*_photo_build(s), "--index", "2"],
        ("--index picks a sample of DATASET_DIR",),
    ),
    Case(
        "build-noise-with-a-photo",
        "build",
        lambda t, s: [*_photo_build(s), "--noise", "mild"],
        ("--noise applies to --perception noisy, not to onnx",),
    ),
    Case(
        "build-seed-with-a-photo",
        "build",
        lambda t, s: [*_photo_build(s), "--seed", "1"],
        ("--perception onnx has no noise to seed",),
    ),
    Case(
        "build-site-noise-with-the-oracle",
        "build-site",
        lambda t, s: ["build-site", str(s.dataset), "--noise", "mild"],
        ("--noise applies to --perception noisy",),
    ),
    Case(
        "build-site-seed-with-the-oracle",
        "build-site",
        lambda t, s: ["build-site", str(s.dataset), "--seed", "2"],
        ("--seed seeds the noisy backend",),
    ),
    Case(
        "adapt-noise-with-the-oracle",
        "adapt",
        lambda t, s: ["adapt", str(s.dataset), "--calibration", "2", "--noise", "harsh"],
        ("--noise applies to --perception noisy",),
    ),
    # --- where the work runs ----------------------------------------------------------------------
    Case(
        "synth-more-workers-than-the-machine-holds",
        "synth",
        lambda t, s: [*_synth(s.scenario)[:-2], "--workers", "100000"],
        ("workers: 100000 worker processes do not fit this machine",),
    ),
    Case(
        "synth-scheduler-unknown-scheme",
        "synth",
        lambda t, s: [*_synth(s.scenario)[:-2], "--scheduler", "garbage://x:y"],
        ("scheduler: expected an address such as tcp://host:8786",),
    ),
    Case(
        "synth-scheduler-no-host",
        "synth",
        lambda t, s: [*_synth(s.scenario)[:-2], "--scheduler", "tcp://"],
        ("scheduler: expected an address",),
    ),
    Case(
        "demo-more-workers-than-the-machine-holds",
        "demo",
        lambda t, s: ["demo", "--workers", "100000"],
        ("do not fit this machine",),
    ),
    Case(
        "demo-scheduler-unknown-scheme",
        "demo",
        lambda t, s: ["demo", "--scheduler", "udp://host:1"],
        ("scheduler: expected an address",),
    ),
    Case(
        "demo-into-an-unrelated-folder",
        "demo",
        lambda t, s: ["demo", "--out", str(_a_folder_of_mine(t))],
        ("not the output of 'meshtwin demo'",),
    ),
    Case(
        "synth-xml-world-with-the-bs-far-outside",
        "synth",
        lambda t, s: _synth(_xml_far_scenario(t)),
        ("world.bs_position_m", "outside the XML scene"),
    ),
    # --- view: its numbers and its --out ----------------------------------------------------------
    Case(
        "view-negative-margin",
        "view",
        lambda t, s: ["view", str(s.twin), "--margin", "-1"],
        ("--margin", "expected a finite number >= 0"),
    ),
    Case(
        "view-nan-margin",
        "view",
        lambda t, s: ["view", str(s.twin), "--margin", "nan"],
        ("--margin", "expected a finite number >= 0"),
    ),
    Case(
        "view-infinite-margin",
        "view",
        lambda t, s: ["view", str(s.twin), "--margin", "inf"],
        ("--margin", "expected a finite number >= 0"),
    ),
    Case(
        "view-negative-paths",
        "view",
        lambda t, s: ["view", str(s.twin), "--paths", "-2"],
        ("--paths", "expected an integer >= 0"),
    ),
    Case(
        "view-into-an-unrelated-folder",
        "view",
        lambda t, s: ["view", str(s.twin), "--out", str(_a_folder_of_mine(t))],
        ("not the output of 'meshtwin view'",),
    ),
    Case(
        "view-into-a-twin-folder",
        "view",
        lambda t, s: ["view", str(s.twin), "--out", str(_twin(t, s, lambda _: None))],
        ("not the output of 'meshtwin view'",),
    ),
    # --- twin.json values -------------------------------------------------------------------------
    Case(
        "reflector-position-nan",
        "simulate",
        lambda t, s: _simulate(
            _edit_twin(t, s, lambda d: _set(_first_reflector(d), "position_m", [None, 1.0, 2.0]))
        ),
        ("twin.json", "position_m: expected 3 finite"),
    ),
    Case(
        "reflector-position-two-coordinates",
        "simulate",
        lambda t, s: _simulate(
            _edit_twin(t, s, lambda d: _set(_first_reflector(d), "position_m", [1.0, 2.0]))
        ),
        ("twin.json", "position_m: expected 3 finite"),
    ),
    Case(
        "reflector-reflectance-negative",
        "simulate",
        lambda t, s: _simulate(
            _edit_twin(t, s, lambda d: _set(_first_reflector(d), "reflectance", -0.5))
        ),
        ("twin.json", "reflectance: expected a finite value >= 0"),
    ),
    Case(
        "reflector-reflectance-infinite",
        "simulate",
        lambda t, s: _simulate(
            _edit_twin(t, s, lambda d: _set(_first_reflector(d), "reflectance", 1e999))
        ),
        ("twin.json", "reflectance: expected a finite value >= 0"),
    ),
    Case(
        "reflector-azimuth-nan",
        "simulate",
        lambda t, s: _simulate(
            _edit_twin(t, s, lambda d: _set(_first_reflector(d), "azimuth_deg", float("nan")))
        ),
        ("twin.json", "azimuth_deg: expected a finite angle"),
    ),
    Case(
        "ue-position-partly-nan",
        "simulate",
        lambda t, s: _simulate(
            _edit_twin(t, s, lambda d: _set(d["ue"], "position_m", [1.0, float("nan"), 1.6]))
        ),
        ("twin.json", "ue.position_m: expected 3 finite"),
    ),
    Case(
        "ue-position-at-the-bs",
        "simulate",
        lambda t, s: _simulate(
            _edit_twin(t, s, lambda d: _set(d["ue"], "position_m", list(d["bs"]["position_m"])))
        ),
        ("the UE must not be at the BS",),
    ),
    Case(
        "reflector-in-view-nan",
        "view",
        lambda t, s: [
            "view",
            str(_edit_twin(t, s, lambda d: _set(_first_reflector(d), "reflectance", -1.0))),
        ],
        ("twin.json", "reflectance: expected a finite value >= 0"),
    ),
    Case(
        "synth-xml-world-missing",
        "synth",
        lambda t, s: _synth(
            _scenario(
                t,
                {
                    **TINY,
                    "ue": {"lanes": [0]},
                    "world": {"kind": "xml", "path": "missing.xml", "lanes_m": [8.0]},
                },
            )
        ),
        ("world.path", "does not exist"),
    ),
    Case(
        "view-sim-missing",
        "view",
        lambda t, s: ["view", str(s.twin), "--sim", str(t / "nope")],
        ("not a simulation folder",),
    ),
]


def _snapshot(folder: Path) -> dict[str, str]:
    """Every file and folder under ``folder``: relative path -> content hash ("dir" for one)."""
    out = {}
    for p in sorted(folder.rglob("*")):
        rel = str(p.relative_to(folder))
        out[rel] = "dir" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_hostile_input(case: Case, inputs: Inputs, tmp_path, capsys):
    argv = case.make(tmp_path, inputs)
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "out")]
    before = _snapshot(tmp_path)
    capsys.readouterr()
    try:
        rc = main(argv)
    except SystemExit as exit_:  # argparse's usage errors
        rc = exit_.code
    assert rc == 2, capsys.readouterr()
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"meshtwin {case.command}: ") and "Traceback" not in err, err
    for needle in case.needles:
        assert needle.format(tmp=tmp_path) in err, (needle, err)
    assert _snapshot(tmp_path) == before, "the command changed, added or removed files"
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["synth", "build", "build-site", "simulate", "adapt"])
def test_an_unwritable_or_file_out_is_refused_before_any_work(
    command, inputs, tmp_path, capsys, monkeypatch
):
    import meshtwin.cli._outdir as outdir

    argv = {
        "synth": _synth(inputs.scenario),
        "build": _build(inputs.dataset),
        "build-site": ["build-site", str(inputs.dataset)],
        "simulate": _simulate(inputs.twin),
        "adapt": ["adapt", str(inputs.dataset), "--calibration", "1"],
    }[command]
    a_file = tmp_path / "a_file"
    a_file.write_bytes(b"keep")
    work = []
    monkeypatch.setattr("meshtwin.data.read_dataset", lambda *a, **k: work.append(a))
    monkeypatch.setattr("meshtwin.twin.DigitalTwin.load", lambda *a, **k: work.append(a))
    for out, needle in [(a_file, "existing file"), (a_file / "sub", "is a file")]:
        assert main([*argv, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"meshtwin {command}: --out {out}: ") and needle in err, err
    # the tests may run as root, who can write anywhere: make the permission check say no
    monkeypatch.setattr(outdir.os, "access", lambda *_: False)
    for out in (tmp_path, tmp_path / "new"):
        assert main([*argv, "--out", str(out), "--force"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"meshtwin {command}: --out {out}: ") and "not writable" in err
    assert not work, "the command read its inputs before checking --out"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]
    assert a_file.read_bytes() == b"keep"


def test_the_catalogue_is_large():
    """The issues ask for at least 60, then 100 hostile inputs across the commands."""
    commands = {c.command for c in CASES}
    assert {"synth", "build", "build-site", "simulate", "view", "adapt", "demo"} <= commands
    assert len({c.id for c in CASES}) == len(CASES)
    assert len(CASES) >= 100
