"""``meshtwin view`` and :mod:`meshtwin.view`: the extents it chooses, the figures' sizes, the
path vertices carried through result files, and the command end to end."""

import csv
import json

import numpy as np
import pytest
from PIL import Image

from meshtwin.cli import main
from meshtwin.view import figures, layout, write_views

from .conftest import _default_site

NEAR = {"size_m": (6.0, 2.0, 8.0), "base_m": (8.0, 25.0, 0.0), "reflector_m": (8.0, 24.0, 3.0)}
FAR = {"size_m": (10.0, 10.0, 20.0), "base_m": (250.0, 300.0, 0.0)}  # no reflector: no path


@pytest.fixture
def twin(make_twin):
    site = _default_site()
    return make_twin(
        objects=[NEAR, FAR, {**NEAR, "base_m": (-10.0, 15.0, 0.0), "reflector_m": (-10, 14, 2)}],
        ue_m=(2.0, 20.0, 1.6),
        info={"source": {"site": site.to_dict()}},
    )


def _point_result(twin):
    from meshtwin.propagation.point_reflector import simulate_point

    site = _default_site()
    return simulate_point(twin, site.l2.patterns, site.l1.patterns)


def test_view_extent_pads_and_keeps_a_minimum_size():
    e = layout.view_extent([[0, 0], [10, 2]], margin_m=1.0, min_span_m=8.0)
    assert (e.x_min, e.x_max) == (-1.0, 11.0)
    assert (e.y_min, e.y_max) == (-3.0, 5.0)  # 4 m + margins grown to 8 m about the centre
    assert e.contains([[0, 0], [10, 2]]).all() and not e.contains([[12, 0]]).any()
    with pytest.raises(ValueError, match="finite point"):
        layout.view_extent(np.full((1, 2), np.nan))


def test_extents_contain_bs_ue_and_vertices_but_not_a_far_outlier(twin):
    result = _point_result(twin)
    assert len(result.path_vertices_m) == result.num_paths == 3
    assert result.path_vertices_m[0].shape == (0, 3)  # line of sight
    np.testing.assert_allclose(result.path_vertices_m[1], [NEAR["reflector_m"]])
    paths = layout.select_paths(twin, result, 5)
    assert [p.rank for p in paths] == [1, 2, 3] and paths[0].kind == "LoS"
    assert paths[1].objects in (("building_1",), ("building_3",))
    top, side = layout.plan_extents(twin, paths, margin_m=3.0)
    verts = np.vstack([p.vertices_m for p in paths])
    must = np.vstack([twin.bs.position_m, twin.ue_position_m, verts])
    assert top.contains(must[:, :2]).all()
    assert side.contains(np.column_stack([layout.range_from_bs(twin, must), must[:, 2]])).all()
    far = twin.objects[1].mesh.vertices_m
    assert not top.contains(far[:, :2]).any()
    assert top.x_max - top.x_min < 60 and top.y_max - top.y_min < 60
    n_obj, n_pts, dist = layout.clipped_objects(twin, top)
    assert n_obj == 1 and n_pts >= len(far) and dist > 300


def test_figures_and_csv_of_a_point_simulation(twin, tmp_path):
    from meshtwin.simulate_run import SimulationRun, read_simulation, write_simulation

    twin.save(tmp_path / "twin")
    run = SimulationRun(str(tmp_path / "twin"), "point", _point_result(twin), 0.0, ())
    write_simulation(run, tmp_path / "sim")
    back = read_simulation(tmp_path / "sim")
    np.testing.assert_allclose(back.path_vertices_m[2], [[-10, 14, 2]])
    report = write_views(tmp_path / "twin", tmp_path / "view", tmp_path / "sim", num_paths=2)
    assert report.num_paths == 2 and report.image.startswith("none:")  # no image: grey canvas
    sizes = {}
    for f in report.files[:3]:
        with Image.open(f) as im:
            sizes[f.name] = im.size
    assert sizes["top.png"] == figures.TOP_PX and sizes["side.png"] == figures.SIDE_PX
    assert sizes["camera.png"][0] == figures.CAMERA_WIDTH_PX
    with (tmp_path / "view" / "paths.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["kind"] for r in rows] == ["LoS", "P"]
    assert json.loads(rows[0]["vertices_m"]) == [] and len(json.loads(rows[1]["vertices_m"])) == 1


def test_old_result_without_vertices_still_loads_and_draws(twin, tmp_path):
    from meshtwin.simulate_run import SimulationRun, read_simulation, write_simulation

    twin.save(tmp_path / "twin")
    run = SimulationRun(str(tmp_path / "twin"), "point", _point_result(twin), 0.0, ())
    write_simulation(run, tmp_path / "sim")
    d = json.loads((tmp_path / "sim" / "result.json").read_text())
    for p in d["paths"]:
        del p["vertices_m"]
    (tmp_path / "sim" / "result.json").write_text(json.dumps(d))
    z = dict(np.load(tmp_path / "sim" / "result.npz"))
    np.savez(tmp_path / "sim" / "result.npz", **{k: v for k, v in z.items() if "vert" not in k})
    assert read_simulation(tmp_path / "sim").path_vertices_m is None
    report = write_views(tmp_path / "twin", tmp_path / "view", tmp_path / "sim")
    assert any("no path vertices" in n for n in report.notes)


def test_cli_view_end_to_end(twin, tmp_path, capsys):
    twin.save(tmp_path / "twin")
    sim, view = tmp_path / "sim", tmp_path / "view"
    assert main(["simulate", str(tmp_path / "twin"), "--out", str(sim)]) == 0
    argv = ["view", str(tmp_path / "twin"), "--sim", str(sim), "--paths", "3", "--out", str(view)]
    assert main(argv) == 0
    out = capsys.readouterr()
    assert "3 paths drawn" in out.out and "no camera image" in out.err
    assert {p.name for p in view.iterdir()} >= {"camera.png", "top.png", "side.png", "paths.csv"}
    assert main(["view", str(tmp_path / "twin"), "--sim", str(tmp_path / "x"), "--out", "o"]) == 2
    assert "not a simulation folder" in capsys.readouterr().err


def test_mesh_mode_carries_sionna_vertices(twin):
    from meshtwin.propagation.sionna_mesh import MeshSimConfig, MeshSimulator

    site = _default_site()
    cfg = MeshSimConfig.of(max_depth=1, samples_per_src=2000, diffuse=False, diffraction=False)
    result = MeshSimulator(twin, site.l2, site.l1, cfg).simulate()
    assert result.num_paths >= 2 and len(result.path_vertices_m) == result.num_paths
    for kind, v in zip(result.path_kind, result.path_vertices_m, strict=True):
        assert v.shape == ((0, 3) if kind == "LoS" else (1, 3))
        if kind == "R" and v[0, 2] > 0.1:  # a wall bounce lies on a near building's face
            assert np.isclose(v[0, 1], 24.0, atol=1e-3) or np.isclose(v[0, 1], 14.0, atol=1e-3)
    paths = layout.select_paths(twin, result, 5)
    top, _ = layout.plan_extents(twin, paths)
    assert top.contains(np.vstack([p.vertices_m for p in paths])[:, :2]).all()


def test_view_refuses_what_it_must_not_draw_or_overwrite(twin, make_twin, tmp_path, capsys):
    twin.save(tmp_path / "twin")
    sim = tmp_path / "sim"
    assert main(["simulate", str(tmp_path / "twin"), "--out", str(sim)]) == 0
    # a simulation of another twin (another UE position): refused, nothing drawn
    other = make_twin(objects=[NEAR], ue_m=(-4.0, 30.0, 1.6), info=twin.info)
    other.save(tmp_path / "other")
    capsys.readouterr()
    argv = ["view", str(tmp_path / "other"), "--sim", str(sim), "--out", str(tmp_path / "v")]
    assert main(argv) == 2
    assert "is a simulation of another twin" in capsys.readouterr().err
    assert not (tmp_path / "v").exists()
    # an unrelated folder is not overwritten without --force
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "top.png").write_bytes(b"my own picture")
    base = ["view", str(tmp_path / "twin"), "--sim", str(sim)]
    assert main([*base, "--out", str(mine)]) == 2
    assert "not the output of 'meshtwin view'" in capsys.readouterr().err
    assert (mine / "top.png").read_bytes() == b"my own picture"
    # an earlier view is its own output: replaced
    assert main([*base, "--out", str(tmp_path / "v2")]) == 0
    assert main([*base, "--out", str(tmp_path / "v2")]) == 0
    # bad margins are argparse errors, before anything is drawn
    for margin in ("-1", "nan", "inf"):
        with pytest.raises(SystemExit):
            main([*base, "--margin", margin, "--out", str(tmp_path / "v3")])
        assert "expected a finite number >= 0" in capsys.readouterr().err
    assert not (tmp_path / "v3").exists()
