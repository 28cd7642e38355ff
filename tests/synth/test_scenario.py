"""Scenario files: the shipped ones validate; bad ones fail naming the key or value."""

import json
from pathlib import Path

import pytest

from meshtwin.synth.scenario import ScenarioError, load_scenario, scenario_from_dict

from .conftest import TINY, write_json

SCENES = Path(__file__).resolve().parents[2] / "scenes"


def test_shipped_scenarios_validate():
    files = sorted(SCENES.glob("*.json"))
    assert [f.stem for f in files] == ["synth31", "synth32", "synth33", "synth34"]
    scenarios = [load_scenario(f) for f in files]
    assert [s.seen for s in scenarios] == [False, True, True, True]
    assert {s.image.lighting for s in scenarios} == {"day", "night"}
    assert {s.world.kind for s in scenarios} == {"procedural", "xml"}
    assert len({(s.bs.latitude_deg, s.bs.heading_deg) for s in scenarios}) == 4


def _bad(change):
    data = json.loads(json.dumps(TINY))
    change(data)
    return data


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (lambda d: d.update(colour="red"), "unknown key 'colour'"),
        (lambda d: d["bs"].update(heigth_m=4), r"bs: unknown key 'heigth_m'"),
        (lambda d: d["world"].update(num_lanes="two"), r"world\.num_lanes: expected an integer"),
        (lambda d: d["world"].update(kind="lidar"), r"world\.kind: expected one of"),
        (lambda d: d["bs"].pop("latitude_deg"), r"bs\.latitude_deg: required key is missing"),
        (lambda d: d["bs"].update(latitude_deg=123.0), r"bs\.latitude_deg: expected a value in"),
        (lambda d: d["image"].update(lighting="dusk"), r"image\.lighting: expected one of"),
        (lambda d: d["ue"].update(lanes=[5]), r"ue\.lanes: lane 5 does not exist"),
        (lambda d: d["traffic"].update(kind_weights={"tram": 1.0}), "unknown vehicle kind 'tram'"),
        (lambda d: d["world"].update(facade_material="cheese"), "unknown material 'cheese'"),
        (lambda d: d["radio"].update(diffuse="yes"), r"radio\.diffuse: expected true or false"),
        (lambda d: d["world"].update(building_height_m=[30, 10]), "min <= max"),
    ],
)
def test_bad_values_name_the_key(tmp_path, change, match):
    f = write_json(tmp_path / "bad.json", _bad(change))
    with pytest.raises(ScenarioError, match=match) as info:
        load_scenario(f)
    assert str(f) in str(info.value)


def test_xml_world_keys_are_checked():
    data = _bad(
        lambda d: d.update(
            world={"kind": "xml", "path": "a.xml", "class_map": {"^car": "spaceship"}}
        )
    )
    with pytest.raises(ScenarioError, match=r"class_map\['\^car'\]: unknown class 'spaceship'"):
        scenario_from_dict(data)


def test_not_json_and_missing_file(tmp_path):
    f = tmp_path / "x.json"
    f.write_text("{ name: tiny")
    with pytest.raises(ScenarioError, match="not valid JSON"):
        load_scenario(f)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_scenario(tmp_path / "none.json")


def test_overrides_are_validated(tiny_file):
    s = load_scenario(tiny_file)
    t = s.with_overrides(num_samples=5, image_width_px=64)
    assert (t.num_samples, t.image.width_px, t.image.height_px) == (5, 64, 135)
    with pytest.raises(ScenarioError, match="num_samples"):
        s.with_overrides(num_samples=0)


def test_the_default_set_has_the_papers_errors_and_consumer_gps_the_previous_ones():
    """The default set: DGPS of at most 0.3 m and every deployment error; ``consumer-gps``:
    the same worlds with the previous consumer GNSS and no deployment error (files of the
    previous format, without an ``errors`` section)."""
    import dataclasses

    from meshtwin.synth.deployment import DeploymentErrors

    for f in sorted(SCENES.glob("synth*.json")):
        paper, consumer = load_scenario(f), load_scenario(SCENES / "consumer-gps" / f.name)
        assert paper.ue.gps_noise_m <= 0.3 and paper.ue.gps_receiver == "dgps"
        assert all(v != 0 for v in dataclasses.astuple(paper.errors)), f.name
        assert consumer.errors == DeploymentErrors() and consumer.ue.gps_receiver == "consumer"
        assert "errors" not in (SCENES / "consumer-gps" / f.name).read_text()
        same = dataclasses.replace(paper, errors=consumer.errors, ue=consumer.ue, source="")
        assert same == dataclasses.replace(consumer, source="")


def test_the_ideal_set_is_the_default_without_any_error():
    """``ideal``: the default set's worlds with no GPS noise and no deployment error, every
    other setting alike (the error-model sweep's third model)."""
    import dataclasses

    from meshtwin.synth.deployment import DeploymentErrors

    for f in sorted(SCENES.glob("synth*.json")):
        paper, ideal = load_scenario(f), load_scenario(SCENES / "ideal" / f.name)
        assert ideal.errors == DeploymentErrors() and ideal.ue.gps_noise_m == 0.0
        ue = dataclasses.replace(paper.ue, gps_noise_m=0.0)
        same = dataclasses.replace(paper, errors=ideal.errors, ue=ue, source="")
        assert same == dataclasses.replace(ideal, source="")
