"""Session fixtures shared by the test folders: tiny synthetic scenarios that ray trace in a few
seconds, generated once per test session."""

import json

import pytest

TINY = {
    "name": "tiny",
    "description": "three samples of a small street for the tests",
    "seen": True,
    "seed": 7,
    "num_samples": 3,
    "bs": {"latitude_deg": 33.42, "longitude_deg": -111.93, "height_m": 4.0, "heading_deg": 120.0},
    "image": {"width_px": 240, "height_px": 135, "lighting": "day"},
    "world": {
        "kind": "procedural",
        "street_length_m": 80.0,
        "num_lanes": 2,
        "num_buildings": 3,
        "num_trees": 2,
        "num_poles": 2,
        "num_parked_cars": 1,
    },
    "traffic": {
        "vehicles_per_pass": [1, 1],
        "kind_weights": {"car": 1.0},
        "pedestrians_per_pass": [0, 1],
        "escort_share": 0.0,
    },
    "ue": {"lanes": [1], "speed_mps": [8.0, 8.0], "max_azimuth_deg": 40.0},
    "radio": {"max_depth": 2, "samples_per_src": 20000},
}

EMPTY = {
    **TINY,
    "name": "empty",
    "num_samples": 4,
    "world": {
        "kind": "procedural",
        "street_length_m": 80.0,
        "num_lanes": 2,
        "num_buildings": 0,
        "num_trees": 0,
        "num_poles": 0,
        "num_parked_cars": 0,
    },
    "traffic": {"vehicles_per_pass": [0, 0], "pedestrians_per_pass": [0, 0]},
    "ue": {"lanes": [0], "speed_mps": [12.0, 12.0], "gps_noise_m": 0.0},
    "radio": {"max_depth": 1, "samples_per_src": 20000, "diffuse": False, "phase_error_deg": 0.0},
}


def write_json(path, data):
    path.write_text(json.dumps(data, indent=1))
    return path


@pytest.fixture(scope="session")
def tiny_file(tmp_path_factory):
    return write_json(tmp_path_factory.mktemp("scen") / "tiny.json", TINY)


@pytest.fixture(scope="session")
def tiny_dataset(tiny_file, tmp_path_factory):
    """The tiny scenario generated through the CLI, in-process, and its folder."""
    from meshtwin.cli import main

    out = tmp_path_factory.mktemp("tiny_out") / "tiny"
    assert main(["synth", str(tiny_file), "--out", str(out), "--workers", "1"]) == 0
    return out


@pytest.fixture(scope="session")
def tiny_ds(tiny_dataset):
    """The tiny dataset read back with :func:`meshtwin.data.read_scenario`."""
    from meshtwin.data import read_scenario

    return read_scenario(tiny_dataset)
