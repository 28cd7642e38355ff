"""``meshtwin build-site`` and ``meshtwin build --site-twin`` on the tiny dataset."""

import json

from meshtwin.cli import main
from meshtwin.data import read_scenario


def test_build_site_then_build_a_later_frame_on_it(tiny_dataset, tmp_path, capsys):
    index = read_scenario(tiny_dataset).index
    last = int(index.max())
    site = tmp_path / "site"
    assert main(["build-site", str(tiny_dataset), "--before", str(last), "--out", str(site)]) == 0
    out = capsys.readouterr().out
    assert "static objects" in out and (site / "site_twin.json").is_file()
    twin = tmp_path / "twin"
    argv = ["build", str(tiny_dataset), "--index", str(last), "--site-twin", str(site)]
    assert main([*argv, "--out", str(twin)]) == 0
    d = json.loads((twin / "twin.json").read_text())
    assert d["info"]["site_twin"]["frame_indices"] == sorted(int(i) for i in index if i < last)
    assert d["info"]["source"]["site_twin"] == str(site)
    capsys.readouterr()
    # no look-ahead: an earlier sample cannot use this site twin
    first = int(index.min())
    argv = ["build", str(tiny_dataset), "--index", str(first), "--site-twin", str(site)]
    assert main([*argv, "--out", str(tmp_path / "early")]) == 2
    err = capsys.readouterr().err.strip()
    assert "no look-ahead" in err and len(err.splitlines()) == 1


def test_build_site_refuses_an_empty_frame_set(tiny_dataset, tmp_path, capsys):
    first = int(read_scenario(tiny_dataset).index.min())
    argv = ["build-site", str(tiny_dataset), "--before", str(first), "--out", str(tmp_path / "s")]
    assert main(argv) == 2
    assert "no frames with a sample index below" in capsys.readouterr().err
