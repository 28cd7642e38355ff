"""The ``meshtwin.cli`` package: one module per command, help for every option, defaults as
documented, and the typed library functions behind the commands."""

import argparse
import json
import re

import numpy as np
import pytest
from PIL import Image

from meshtwin import cli
from meshtwin.cli import build_parser, main
from meshtwin.cli._common import perception_options

NAMES = [
    "selfcheck",
    "synth",
    "build",
    "build-site",
    "simulate",
    "predict",
    "view",
    "calibrate",
    "adapt",
    "demo",
]


def _subparsers(parser):
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return action.choices


def test_every_command_is_a_module_with_add_parser_and_run():
    assert [m.__name__.rsplit(".", 1)[-1].replace("_", "-") for m in cli.COMMANDS] == NAMES
    for module in cli.COMMANDS:
        assert callable(module.add_parser) and callable(module.run)
    assert list(_subparsers(build_parser())) == NAMES


def test_root_help_lists_each_command_on_one_line(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for name in NAMES:
        assert re.search(rf"^    {name} +\S", out, re.MULTILINE), (name, out)
    assert "meshtwin COMMAND --help" in out


def test_every_option_explains_itself():
    for name, sub in _subparsers(build_parser()).items():
        assert sub.description, name
        for action in sub._actions:
            assert action.help and action.help != argparse.SUPPRESS, (name, action.dest)


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["synth", "f.json", "--out", "o"], {"seed": None, "samples": None, "workers": None}),
        (
            ["build", "--out", "o"],
            {
                "perception": None,
                # None: not given (an error with a backend other than noisy; mild for noisy)
                "noise": None,
                "seed": None,
                "depth_kind": "relative",
                "mesh_method": "grid",
                "solid": False,
                "triangle_budget": 1500,
                "site": None,
            },
        ),
        (["simulate", "t", "--out", "o"], {"mode": "point", "max_depth": 2, "site": None}),
        (
            ["adapt", "d", "--out", "o"],
            {
                "calibration": 100,
                "mode": "point",
                "method": "linear",
                "solver": "sgd",
                "epochs": 3000,
                "iterations": 30,
                "samples_per_src": 20000,
                "max_depth": 2,
                "perception": "oracle",
                "noise": None,
                "seed": 0,
            },
        ),
        (["demo"], {"out": "runs/demo", "samples": None, "fresh": False}),
        (["demo", "--fresh"], {"fresh": True}),
    ],
)
def test_defaults(argv, expected):
    args = build_parser().parse_args(argv)
    assert {k: getattr(args, k) for k in expected} == expected


def test_parent_parsers_are_fresh():
    a = perception_options(["oracle"], "oracle", "x")
    b = perception_options(["oracle"], "oracle", "x")
    a.set_defaults(noise="harsh")
    assert b.parse_args([]).noise is None  # not given: DEFAULT_NOISE where it applies


def test_out_is_required_where_it_was(capsys):
    for argv in (["synth", "f.json"], ["build"], ["simulate", "t"], ["adapt", "d"]):
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2
        assert "--out" in capsys.readouterr().err


def test_typed_library_functions(tiny_dataset, tmp_path):
    from meshtwin.adapt_run import fit_adaptation
    from meshtwin.simulate_run import simulate_saved_twin, write_simulation
    from meshtwin.workflows import BuildError, build_and_save, perceive

    with pytest.raises(BuildError, match="give either"):
        perceive()
    site = tiny_dataset / "site.json"
    photo = tmp_path / "photo.png"
    Image.fromarray(np.zeros((135, 240, 3), np.uint8)).save(photo)
    with pytest.raises(BuildError, match="ground-truth sidecars"):
        perceive(image=photo, ue_gps=(33.4, -111.9), site=site, perception="oracle")
    inputs = perceive(dataset=tiny_dataset, index=1, perception="noisy", noise="clean")
    assert inputs.source["perception"] == "noisy:clean" and inputs.ue_latlon_deg.shape == (2,)
    built = build_and_save(inputs, tmp_path / "twin")
    assert {"load", "perception", "export"} <= set(built.timings_s)
    assert (tmp_path / "twin" / "twin.json").is_file()
    run = simulate_saved_twin(tmp_path / "twin", mode="point")
    d = write_simulation(run, tmp_path / "sim")
    assert d == json.loads((tmp_path / "sim" / "result.json").read_text())
    assert d["best_l2_beam"] == int(np.argmax(run.result.l2_powers)) and run.flags == ()
    with pytest.raises(ValueError, match="more samples than the dataset's 3"):
        fit_adaptation(tiny_dataset, tmp_path / "ad", calibration=9)


def test_an_interrupt_inside_the_ray_tracer_is_an_interrupt(
    tiny_file, tmp_path, capsys, monkeypatch
):
    """Dr.Jit re-raises a Ctrl-C that lands in a traced loop as a RuntimeError caused by the
    KeyboardInterrupt; it ends like any interrupt: one line, exit 130."""
    from meshtwin.cli._common import caused_by_interrupt

    def interrupted(*_, **__):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as err:
            raise RuntimeError("dr.while_loop(): encountered an exception (see above).") from err

    monkeypatch.setattr("meshtwin.synth.generate.generate_scenario", interrupted)
    assert main(["synth", str(tiny_file), "--out", str(tmp_path / "o"), "--workers", "1"]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert [ln for ln in err if ln.startswith("meshtwin")] == [
        "meshtwin synth: interrupted; finished samples are kept, and the same command resumes"
    ]
    assert not caused_by_interrupt(RuntimeError("a bug"))
    with pytest.raises(RuntimeError, match="a bug"):  # any other error stays a bug
        monkeypatch.setattr(
            "meshtwin.synth.generate.generate_scenario",
            lambda *a, **k: (_ for _ in ()).throw(RuntimeError("a bug")),
        )
        main(["synth", str(tiny_file), "--out", str(tmp_path / "o2"), "--workers", "1"])
