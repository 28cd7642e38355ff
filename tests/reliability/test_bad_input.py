"""Bad input is refused on one line (``meshtwin COMMAND: FILE or OPTION: reason``, exit 2):
non-finite or out-of-range scenario numbers, lanes behind the BS (which hung the traffic planner),
a negative seed, a UE fix far from the BS or not finite."""

import json
import types

import numpy as np
import pytest

from meshtwin.cli import main
from tests.conftest import TINY, write_json


def _one_error_line(capsys, command: str, *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"meshtwin {command}: ") and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, (needle, err)
    return err


XML_WORLD = {"kind": "xml", "path": "street.xml", "lanes_m": [-20.0]}


@pytest.mark.parametrize(
    ("section", "change", "key"),
    [
        ("radio", {"tx_power_dbm": float("nan")}, "radio.tx_power_dbm"),
        ("radio", {"tx_power_dbm": float("inf")}, "radio.tx_power_dbm"),
        ("radio", {"noise_figure_db": float("nan")}, "radio.noise_figure_db"),
        ("radio", {"noise_figure_db": float("-inf")}, "radio.noise_figure_db"),
        ("radio", {"tx_power_dbm": 200.0}, "radio.tx_power_dbm"),
        ("bs", {"latitude_deg": float("nan")}, "bs.latitude_deg"),
        ("ue", {"speed_mps": [8.0, 1e6]}, "ue.speed_mps"),
        ("traffic", {"speed_mps": [4.0, float("inf")]}, "traffic.speed_mps"),
        ("world", XML_WORLD, "world.lanes_m[0]"),
        ("world", {**XML_WORLD, "lanes_m": [12.0, 1e5]}, "world.lanes_m[1]"),
        ("seed", -1, "seed"),
    ],
)
def test_synth_refuses_bad_scenario_numbers(tmp_path, capsys, section, change, key):
    scenario = json.loads(json.dumps(TINY))
    if isinstance(change, dict) and section != "world":
        scenario[section] = {**scenario[section], **change}
    else:
        scenario[section] = change
    if section == "world":
        scenario["ue"] = {**scenario["ue"], "lanes": [0]}
    path = write_json(tmp_path / "bad.json", scenario)  # NaN/Infinity as JSON writes them
    out = tmp_path / "out"
    # before: NaN powers with exit 0, or (lanes behind the BS) an endless loop
    assert main(["synth", str(path), "--out", str(out), "--workers", "1"]) == 2
    _one_error_line(capsys, "synth", key)
    assert not out.exists()


def test_the_traffic_planner_is_bounded(tiny_file):
    """Even a scenario that bypassed the checks cannot make the planner loop."""
    import dataclasses

    from meshtwin.synth.scenario import ScenarioError, XMLWorld, load_scenario
    from meshtwin.synth.traffic import dynamic_pool, pass_plans

    scenario = load_scenario(tiny_file)
    scenario = dataclasses.replace(scenario, world=XMLWorld(path="x.xml", lanes_m=(-20.0,)))
    scenario = dataclasses.replace(scenario, ue=dataclasses.replace(scenario.ue, lanes=(0,)))
    world = types.SimpleNamespace(
        lanes_m=np.array([-20.0]),
        lane_directions=np.array([1]),
        street_length_m=80.0,
        sidewalks_m=np.array([-25.0]),
        street_angle_deg=90.0,
    )
    with pytest.raises(ScenarioError, match=r"world\.lanes_m\[0\]"):
        pass_plans(scenario, world, dynamic_pool(scenario))


@pytest.mark.parametrize("command", ["build", "build-site", "synth"])
def test_a_negative_seed_is_a_usage_error(tmp_path, capsys, command):
    argv = {"build": ["build", "d", "--index", "1"], "build-site": ["build-site", "d"]}
    argv = argv.get(command, ["synth", "s.json"])
    with pytest.raises(SystemExit) as info:
        main([*argv, "--seed", "-1", "--out", str(tmp_path / "o")])
    assert info.value.code == 2
    _one_error_line(capsys, command, "--seed", "expected an integer >= 0")


@pytest.mark.parametrize(
    ("gps", "needle"), [("34.0,-111.93", "m from the BS"), ("nan,nan", "not a finite")]
)
def test_build_refuses_a_ue_fix_far_from_the_bs(tiny_dataset, tmp_path, capsys, gps, needle):
    from PIL import Image

    from meshtwin.data import load_site

    site_file = tiny_dataset / "site.json"
    k = load_site(site_file).camera.intrinsics
    photo = tmp_path / "photo.png"
    Image.fromarray(np.zeros((k.height_px, k.width_px, 3), np.uint8)).save(photo)
    out = tmp_path / "o"
    argv = ["build", "--image", str(photo), "--ue-gps", gps, "--site", str(site_file)]
    assert main([*argv, "--out", str(out)]) == 2
    _one_error_line(capsys, "build", "--ue-gps", needle)
    assert not out.exists()


@pytest.fixture(scope="module")
def saved_twin(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("rel_twin") / "twin"
    assert main(["build", str(tiny_dataset), "--index", "1", "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize(
    ("position", "needle"),
    [
        ([float("nan"), 10.0, 1.6], "ue.position_m: expected 3 finite ENU coordinates"),
        ([5000.0, 0.0, 1.6], "m from the BS"),
    ],
)
def test_simulate_refuses_a_bad_ue_position(saved_twin, tmp_path, capsys, position, needle):
    import shutil

    twin = tmp_path / "twin"
    shutil.copytree(saved_twin, twin)
    d = json.loads((twin / "twin.json").read_text())
    d["ue"]["position_m"] = position
    (twin / "twin.json").write_text(json.dumps(d))
    capsys.readouterr()
    out = tmp_path / "sim"
    # before: NaN powers written with exit 0
    assert main(["simulate", str(twin), "--out", str(out)]) == 2
    _one_error_line(capsys, "simulate", str(twin / "twin.json"), "ue.position_m", needle)
    assert not out.exists()


def test_synth_stops_when_every_power_is_nan_or_zero(tiny_file, tmp_path, capsys, monkeypatch):
    """Radio settings within their bounds can still give no usable power (e.g. a measured
    pattern file of zeros): the run stops on the first such sample, which is not written."""
    from meshtwin.synth import generate as gen

    real = gen.measure_beam_powers

    def silent(*args, **kwargs):
        powers, clean = real(*args, **kwargs)
        return np.zeros_like(powers), clean

    monkeypatch.setattr(gen, "measure_beam_powers", silent)
    out = tmp_path / "out"
    assert main(["synth", str(tiny_file), "--out", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err.replace("\r", "\n").splitlines()
    err = [ln for ln in err if ln.strip() and not ln.startswith("tiny:")]  # the progress bar
    assert len(err) == 1 and err[0].startswith("meshtwin synth: tiny: sample 0: "), err
    assert "every beam power is NaN or zero" in err[0] and "tx_power_dbm" in err[0]
    assert not (out / ".records").exists() or not any((out / ".records").iterdir())


@pytest.mark.parametrize("command", ["simulate", "build"])
def test_a_full_disk_is_one_line_and_leaves_nothing(
    saved_twin, tiny_dataset, tmp_path, capsys, monkeypatch, command
):
    import errno

    from meshtwin import _io

    real = _io.os.fdopen

    class Full:
        def __init__(self, f):
            self.f = f

        def write(self, _data):
            raise OSError(errno.ENOSPC, "No space left on device")

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

    monkeypatch.setattr(_io.os, "fdopen", lambda *a, **k: Full(real(*a, **k)))
    out = tmp_path / "o"
    argv = {
        "simulate": ["simulate", str(saved_twin), "--mode", "point"],
        "build": ["build", str(tiny_dataset), "--index", "1"],
    }[command]
    assert main([*argv, "--out", str(out)]) == 2
    _one_error_line(capsys, command, "No space left on device")
    assert not out.exists()
    assert not [p for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]
