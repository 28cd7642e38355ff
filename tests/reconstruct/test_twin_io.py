"""Twin exports round-trip: JSON via DigitalTwin.load, GLB via trimesh, XML via Sionna."""

import json

import numpy as np
import pytest
import trimesh

from meshtwin.twin import DigitalTwin


@pytest.fixture(scope="module")
def twin(make_twin):
    return make_twin(sample=1, ue_antenna_height_m=1.6, source={"index": 2})


@pytest.fixture(scope="module")
def saved(twin, tmp_path_factory):
    return twin.save(tmp_path_factory.mktemp("twin") / "out")


def test_json_round_trip(twin, saved):
    back = DigitalTwin.load(saved)
    assert [o.name for o in back.objects] == [o.name for o in twin.objects]
    for a, b in zip(twin.objects, back.objects, strict=True):
        assert (a.class_name, a.material, a.is_ue, a.object_id) == (
            b.class_name,
            b.material,
            b.is_ue,
            b.object_id,
        )
        np.testing.assert_array_equal(a.points_m, b.points_m)
        if a.reflector is None:
            assert b.reflector is None
        else:
            np.testing.assert_allclose(a.reflector.position_m, b.reflector.position_m)
            assert a.reflector.reflectance == b.reflector.reflectance
        if a.mesh is not None:
            np.testing.assert_allclose(a.mesh.vertices_m, b.mesh.vertices_m, atol=1e-5)
            np.testing.assert_array_equal(a.mesh.faces, b.mesh.faces)
    np.testing.assert_allclose(back.ue_position_m, twin.ue_position_m)
    assert back.camera.intrinsics == twin.camera.intrinsics
    np.testing.assert_allclose(back.camera.pose.rotation, twin.camera.pose.rotation)
    assert back.info["source"] == {"index": 2}
    pos, gamma = back.reflectors()
    pos0, gamma0 = twin.reflectors()
    np.testing.assert_allclose(pos, pos0)
    np.testing.assert_array_equal(gamma, gamma0)
    assert json.loads((saved / "twin.json").read_text())["format"] == "meshtwin-twin/1"


def test_glb_has_one_coloured_node_per_object(twin, saved):
    scene = trimesh.load(saved / "twin.glb")
    meshed = {o.name for o in twin.objects if o.mesh is not None} | {"ground"}
    assert set(scene.graph.nodes_geometry) == meshed
    car = next(o for o in twin.objects if o.class_name == "car" and o.mesh is not None)
    g = scene.geometry[car.name]
    assert len(g.faces) == len(car.mesh.faces)
    colours = g.visual.face_colors
    assert np.all(colours[:, :3] == colours[0, :3]) and colours[0, 0] > colours[0, 1]


def test_sionna_scene_loads_with_names_and_materials(twin, saved):
    from meshtwin._sionna import import_sionna_rt

    rt = import_sionna_rt()
    scene = rt.load_scene(str(saved / "sionna" / "scene.xml"), merge_shapes=False)
    scene.frequency = 60e9
    expected = {m.name: m for m in twin.radio_objects()}
    assert set(scene.objects) == set(expected)
    from meshtwin.materials import MATERIALS

    for name, obj in scene.objects.items():
        spec = MATERIALS[expected[name].material]
        mat = obj.radio_material
        assert mat.name == f"meshtwin-{spec.name}"
        assert float(mat.relative_permittivity[0]) == pytest.approx(spec.relative_permittivity)
        assert float(mat.conductivity[0]) == pytest.approx(spec.conductivity_s_per_m, rel=1e-6)
        assert float(mat.scattering_coefficient[0]) == pytest.approx(spec.scattering_coefficient)
    ue = next(o for o in twin.objects if o.is_ue)
    assert ue.name not in scene.objects  # the UE transmits from its car


def test_saving_again_replaces_only_the_twin_files(twin, tmp_path):
    out = tmp_path / "t"
    twin.save(out)
    own = sorted(p.name for p in out.iterdir())
    (out / "notes.txt").write_text("the user's")
    (out / "meshes" / "stale.ply").write_text("old")
    twin.save(out)
    # a file that is not the twin's is kept; the twin's own folders are replaced as a whole
    assert (out / "notes.txt").read_text() == "the user's"
    assert not (out / "meshes" / "stale.ply").exists()
    assert sorted(p.name for p in out.iterdir()) == sorted([*own, "notes.txt"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t"]


def test_failed_save_keeps_the_previous_twin(twin, tmp_path, monkeypatch):
    out = twin.save(tmp_path / "t")
    before = (out / "twin.json").read_text()

    def boom(self, folder):
        raise RuntimeError("disk full")

    monkeypatch.setattr(DigitalTwin, "_write_sionna", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        twin.save(out)
    assert (out / "twin.json").read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t"]


def test_load_rejects_a_non_twin(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"no twin\.json"):
        DigitalTwin.load(tmp_path)
    (tmp_path / "twin.json").write_text(json.dumps({"format": "other/1"}))
    with pytest.raises(ValueError, match=r"expected format 'meshtwin-twin/1'"):
        DigitalTwin.load(tmp_path)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("position_m", [float("nan"), 1.0, 2.0], "position_m: expected 3 finite"),
        ("position_m", [1.0, 2.0], "position_m: expected 3 finite"),
        ("reflectance", -0.5, "reflectance: expected a finite value >= 0"),
        ("reflectance", float("inf"), "reflectance: expected a finite value >= 0"),
    ],
)
def test_a_bad_point_reflector_in_twin_json_is_named(saved, tmp_path, field, value, message):
    import shutil

    folder = tmp_path / "twin"
    shutil.copytree(saved, folder)
    d = json.loads((folder / "twin.json").read_text())
    obj = next(o for o in d["objects"] if o["reflector"] is not None)
    obj["reflector"][field] = value
    (folder / "twin.json").write_text(json.dumps(d))
    with pytest.raises(ValueError, match=message) as err:
        DigitalTwin.load(folder)
    assert obj["name"] in str(err.value) and "twin.json" in str(err.value)


def test_a_non_finite_ue_in_twin_json_is_named(saved, tmp_path):
    import shutil

    folder = tmp_path / "twin"
    shutil.copytree(saved, folder)
    d = json.loads((folder / "twin.json").read_text())
    d["ue"]["position_m"] = [1.0, float("nan"), 1.6]
    (folder / "twin.json").write_text(json.dumps(d))
    with pytest.raises(ValueError, match=r"ue\.position_m: expected 3 finite ENU"):
        DigitalTwin.load(folder)


@pytest.mark.parametrize(
    ("where", "message"),
    [
        ("bs", "nearer than its far-field distance"),
        ("below", "on or below the ground"),
        ("nan", "expected 3 finite ENU coordinates"),
    ],
)
def test_the_mesh_mode_refuses_a_ue_it_cannot_trace_from(twin, where, message):
    from meshtwin.data import Site
    from meshtwin.propagation.sionna_mesh import MeshSimulator

    site = Site("t", 33.42, -111.93, 4.0, 120.0)
    ue = {
        "bs": np.asarray(twin.bs.position_m, dtype=float) + [0.1, 0.0, 0.0],
        "below": np.array([10.0, 0.0, -0.5]),
        "nan": np.array([10.0, np.nan, 1.6]),
    }[where]
    with pytest.raises(ValueError, match=message):
        MeshSimulator(twin, site.l2, site.l1).check_ue(ue)
