"""The defects found reading the code (issue 14), each with the test that would have caught it;
and the safe resume of ``meshtwin synth`` (the fingerprint), XML worlds named like the traffic,
a failed ``adapt`` leaving nothing behind."""

import dataclasses
import importlib.util
import json
import re
import shutil
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from meshtwin.cli import main
from tests.conftest import TINY

REPO = Path(__file__).resolve().parents[2]


# --- the end-to-end network's training set --------------------------------------------------------


def test_the_e2e_training_set_counts_each_calibration_sample_once():
    from meshtwin.benchmark.methods import e2e_training_keys

    seen = types.SimpleNamespace(name="a", seen=True, train=np.array([0, 1, 2, 3]))
    unseen = types.SimpleNamespace(name="b", seen=False, train=np.zeros(0, int))
    # a seen scenario's calibration samples come from its train split
    data = types.SimpleNamespace(scenarios=(seen, unseen), cal_keys=(("a", 1), ("a", 3), ("b", 7)))
    keys = e2e_training_keys(data)
    assert keys == [("a", 0), ("a", 1), ("a", 2), ("a", 3), ("b", 7)]  # before: a/1, a/3 twice
    assert len(set(keys)) == len(keys)


# --- selfcheck ------------------------------------------------------------------------------------


def _analytic_paths():
    from meshtwin.constants import CARRIER_FREQUENCY_HZ, SPEED_OF_LIGHT_M_S, WAVELENGTH_M
    from meshtwin.selfcheck import metal_reflection_power

    d = np.array([10.0, np.sqrt(500.0)])
    power = (WAVELENGTH_M / (4 * np.pi * d)) ** 2
    power[1] *= metal_reflection_power(20.0 / d[1], CARRIER_FREQUENCY_HZ)
    return d / SPEED_OF_LIGHT_M_S, np.array([0.0, np.degrees(np.arctan2(20.0, 10.0))]), power


def test_selfcheck_compares_the_reflection_power_and_bounds_the_trace_time():
    from meshtwin.constants import CARRIER_FREQUENCY_HZ
    from meshtwin.selfcheck import (
        TRACE_TIME_LIMIT_S,
        _compare_with_analytic,
        metal_reflection_power,
    )

    assert 0.99 < metal_reflection_power(0.894, CARRIER_FREQUENCY_HZ) < 1.0
    tau, phi, power = _analytic_paths()
    ok = {r.name: r.ok for r in _compare_with_analytic(tau, phi, power, 1.0)}
    assert all(ok.values()) and "sionna reflection power [dB]" in ok
    weak = power * np.array([1.0, 10 ** (-1 / 10)])  # the reflection 1 dB too weak
    bad = {r.name for r in _compare_with_analytic(tau, phi, weak, 1.0) if not r.ok}
    assert bad == {"sionna reflection power [dB]"}  # before: never compared
    slow = {
        r.name for r in _compare_with_analytic(tau, phi, power, TRACE_TIME_LIMIT_S + 1) if not r.ok
    }
    assert slow == {"sionna trace time"}  # before: always ok


# --- benchmarks/twin_build.py ---------------------------------------------------------------------


def _benchmark_module(name: str):
    sys.path.insert(0, str(REPO / "benchmarks"))
    try:
        spec = importlib.util.spec_from_file_location(name, REPO / "benchmarks" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(REPO / "benchmarks"))
    return module


def test_the_twin_build_benchmark_uses_the_last_ue_fix_like_the_build(tiny_ds, tmp_path):
    from meshtwin.workflows import twin_for_sample

    ue = tiny_ds.ue_latlon_deg  # (n, 1, 2): prepend an older fix 0.0002 deg (22 m) away
    ds = dataclasses.replace(tiny_ds, ue_latlon_deg=np.concatenate([ue + 2e-4, ue], axis=1))
    rows, twin = _benchmark_module("twin_build").time_builds(ds, 1, 0, None, tmp_path)
    assert len(rows) == 1 and len(rows[0]) == 5
    built = twin_for_sample(ds, 1)
    np.testing.assert_array_equal(twin.ue_position_m, built.ue_position_m)  # before: 1st fix
    first = twin_for_sample(dataclasses.replace(ds, ue_latlon_deg=ds.ue_latlon_deg[:, :1]), 1)
    assert np.linalg.norm(twin.ue_position_m[:2] - first.ue_position_m[:2]) > 5.0


def test_the_propagation_benchmark_times_what_the_pipeline_runs():
    source = (REPO / "benchmarks" / "propagation.py").read_text()
    timed = re.search(r"for _ in range\(POINT_REPEATS\):\s+point = simulate_point\(", source)
    assert timed, "the point mode must be timed through simulate_point, as the commands call it"
    assert "no command calls it" in source  # the batched kernel is labelled as such


# --- the project stands on its own ----------------------------------------------------------------


def _text_files():
    for pattern in ("meshtwin/**/*.py", "benchmarks/*.py", "compare/*.py", "tests/**/*.py"):
        yield from REPO.glob(pattern)
    yield from REPO.glob("*.md")
    yield from REPO.glob("docs/*.md")
    yield from REPO.glob("scenes/**/*.md")


def test_cited_documents_are_in_the_repository():
    cited = re.compile(r"docs/(?:notes/)?[\w.-]+\.md")
    missing, vague = [], []
    for path in _text_files():
        text = path.read_text(encoding="utf-8")
        missing += [f"{path.name}: {c}" for c in cited.findall(text) if not (REPO / c).is_file()]
        vague += [f"{path.name}: {m}" for m in re.findall(r"\bnotes §[\d.]+", text)]
    assert not missing, missing
    assert not vague, f"cite the note by its file (docs/notes/<note>.md §N): {vague}"


# --- synth: the fingerprint of a generated folder -------------------------------------------------


def test_resuming_with_the_same_settings_skips_everything(
    tiny_dataset, tiny_file, tmp_path, capsys
):
    out = tmp_path / "ds"
    shutil.copytree(tiny_dataset, out)
    fingerprint = (out / "fingerprint.json").read_bytes()
    assert main(["synth", str(tiny_file), "--out", str(out), "--workers", "1"]) == 0
    assert "wrote 0 samples, skipped 3" in capsys.readouterr().out
    assert (out / "fingerprint.json").read_bytes() == fingerprint
    d = json.loads(fingerprint)
    assert d["scenario"]["seed"] == TINY["seed"] and "description" not in d["scenario"]


def test_a_folder_from_before_fingerprints_is_resumed_and_gets_one(
    tiny_dataset, tiny_file, tmp_path
):
    out = tmp_path / "ds"
    shutil.copytree(tiny_dataset, out)
    (out / "fingerprint.json").unlink()
    assert main(["synth", str(tiny_file), "--out", str(out), "--workers", "1"]) == 0
    assert json.loads((out / "fingerprint.json").read_text())["scenario"]["num_samples"] == 3


def test_the_library_checks_the_fingerprint_before_any_work(tiny_dataset, tiny_file, tmp_path):
    from meshtwin.synth.generate import generate_scenario
    from meshtwin.synth.scenario import load_scenario

    out = tmp_path / "ds"
    shutil.copytree(tiny_dataset, out)
    before = sorted(p.name for p in out.rglob("*"))
    scenario = load_scenario(tiny_file).with_overrides(seed=8)
    with pytest.raises(ValueError, match=r"fingerprint\.json: .*seed 7 \(now 8\)"):
        generate_scenario(scenario, out)  # before: seed-8 samples appended to the seed-7 passes
    assert sorted(p.name for p in out.rglob("*")) == before


# --- XML worlds named like the traffic ------------------------------------------------------------


def test_static_names_leave_the_dynamic_namespace():
    from meshtwin.synth.scenario import scenario_from_dict
    from meshtwin.synth.traffic import dynamic_pool
    from meshtwin.synth.world import DYNAMIC_NAME_RE, static_names

    names = ["car_0", "ue", "person_3", "world_car_0", "building_1", "truck_12", "car_parked"]
    assert static_names(names) == [
        "world_world_car_0",
        "world_ue",
        "world_person_3",
        "world_car_0",
        "building_1",
        "world_truck_12",
        "car_parked",
    ]
    traffic = {"vehicles_per_pass": [2, 3], "kind_weights": {"car": 1, "van": 1, "bus": 1}}
    pool = dynamic_pool(scenario_from_dict({**TINY, "traffic": traffic}))
    assert all(DYNAMIC_NAME_RE.fullmatch(p.name) for p in pool)


def test_an_xml_world_named_like_the_traffic_generates(tmp_path, capsys):
    import trimesh

    shapes = []
    for k, name in enumerate(["car_0", "ue", "person_0", "world_car_0"]):
        box = trimesh.creation.box(extents=[3, 3, 3])
        box.apply_translation([20 + 5 * k, 10, 1.5])
        box.export(tmp_path / f"b{k}.ply", encoding="binary")
        shapes.append(
            f'<shape type="ply" id="{name}"><string name="filename" value="b{k}.ply"/>'
            '<ref id="mat-itu_concrete" name="bsdf"/></shape>'
        )
    (tmp_path / "scene.xml").write_text(
        '<scene version="2.1.0"><bsdf type="itu-radio-material" id="mat-itu_concrete">'
        '<string name="type" value="concrete"/><float name="thickness" value="0.2"/></bsdf>'
        + "".join(shapes)
        + "</scene>"
    )
    scenario = {
        **TINY,
        "num_samples": 2,
        "traffic": {**TINY["traffic"], "pedestrians_per_pass": [1, 1]},
        "ue": {**TINY["ue"], "lanes": [0]},
        "world": {"kind": "xml", "path": "scene.xml", "lanes_m": [8.0]},
    }
    (tmp_path / "s.json").write_text(json.dumps(scenario))
    out = tmp_path / "out"
    # before: "object names must be unique" (a traceback from the worker)
    assert main(["synth", str(tmp_path / "s.json"), "--out", str(out), "--workers", "1"]) == 0
    meta = json.loads((out / "ground_truth" / "sample_1" / "sample.json").read_text())
    parts = {p["name"]: o["dynamic"] for o in meta["objects"] for p in o["parts"]}
    assert parts["world_world_car_0"] is parts["world_ue"] is parts["world_person_0"] is False
    assert parts["ue"] is parts["car_0"] is True


# --- a failed adapt leaves nothing behind ---------------------------------------------------------


def test_a_failed_adapt_leaves_no_folder(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "deeper" / "adapt"
    # 3 samples are too few for the fit: it fails after simulating them
    assert main(["adapt", str(tiny_dataset), "--calibration", "3", "--out", str(out)]) == 2
    assert "at least" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []  # before: an empty output folder was left


# --- two runs into one --out (issue 34) ----------------------------------------------------------


def test_a_second_synth_into_a_folder_being_written_is_refused(tiny_file, tmp_path, capsys):
    import subprocess

    out = tmp_path / "out"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time\n"
            "from meshtwin.cli._outdir import lock_out\n"
            f"with lock_out({str(out)!r}):\n"
            "    print('locked', flush=True)\n"
            "    time.sleep(60)\n",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        argv = ["synth", str(tiny_file), "--out", str(out), "--workers", "1", "--seed", "2"]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert f"another meshtwin run (pid {holder.pid}) is writing into this folder" in err
        assert sorted(p.name for p in out.iterdir()) == [".meshtwin.lock"]  # nothing written
    finally:
        holder.kill()
        holder.wait()
        holder.stdout.close()
    # a lock that no process holds any more (the holder was killed) does not block the rerun
    assert main([*argv, "--samples", "1"]) == 0
