"""Static worlds: procedural streets and foreign XML scenes."""

import numpy as np
import pytest
import trimesh

from meshtwin.synth.scenario import ScenarioError, scenario_from_dict
from meshtwin.synth.world import build_static_world, site_to_world

from .conftest import TINY


def test_procedural_world_has_every_class_and_is_deterministic():
    s = scenario_from_dict(
        {
            **TINY,
            "world": {
                "kind": "procedural",
                "num_buildings": 6,
                "glass_facade_share": 1.0,
                "num_poles": 6,
                "sign_share": 1.0,
                "num_trees": 4,
            },
        }
    )
    w1, w2 = build_static_world(s), build_static_world(s)
    classes = {o.class_name for o in w1.objects}
    assert classes == {"ground", "building", "tree", "pole", "sign", "car"}
    materials = {o.material for o in w1.objects}
    assert {"asphalt", "concrete", "glass", "metal", "wood", "vegetation"} <= materials
    for a, b in zip(w1.objects, w2.objects, strict=True):
        assert a.name == b.name
        np.testing.assert_array_equal(a.vertices_m, b.vertices_m)
    # closed solids (boxes, cylinders, crowns) are watertight with outward normals
    for o in w1.objects:
        if o.name != "ground":
            m = o.to_trimesh()
            assert m.is_watertight, o.name
            assert m.volume > 0, o.name


def test_street_is_across_the_view():
    s = scenario_from_dict({**TINY, "bs": {**TINY["bs"], "heading_deg": 90.0}})  # facing east
    w = build_static_world(s)
    np.testing.assert_allclose(w.lanes_m, 6.0 + 3.5 * np.array([0.5, 1.5]))
    # site x (boresight) is east for heading 90
    np.testing.assert_allclose(site_to_world(np.array([1.0, 0, 0]), 90.0), [1, 0, 0], atol=1e-12)
    buildings = [o for o in w.objects if o.class_name == "building"]
    assert all(o.bounds_m[0, 0] > w.lanes_m.max() for o in buildings)


def test_seed_changes_the_layout():
    a = build_static_world(scenario_from_dict(TINY))
    b = build_static_world(scenario_from_dict({**TINY, "seed": 8}))
    heights = [o.bounds_m[1, 2] for o in a.objects if o.name.startswith("building")]
    heights_b = [o.bounds_m[1, 2] for o in b.objects if o.name.startswith("building")]
    assert heights != heights_b


def _xml_scenario(path, **world):
    return scenario_from_dict(
        {
            **TINY,
            "ue": {"lanes": [0]},
            "world": {"kind": "xml", "path": str(path), "lanes_m": [8.0], **world},
        }
    )


def test_foreign_sionna_scene_loads_with_classes_and_materials_mapped():
    s = _xml_scenario(
        "builtin:simple_street_canyon",
        bs_position_m=[0.0, -8.0],
        class_map={"^floor$": "ground", "^building": "building"},
    )
    w = build_static_world(s)
    by_name = {o.name: o for o in w.objects}
    assert by_name["floor"].class_name == "ground"
    assert by_name["building_1"].class_name == "building"
    # materials undefined at 60 GHz in Sionna are replaced; defined ones kept
    assert by_name["building_4"].material == "marble"
    assert by_name["building_2"].material == "brick"
    assert by_name["building_1"].material == "glass"
    # translated so that the BS stands at the origin
    assert by_name["floor"].bounds_m[0, 1] == pytest.approx(-60.3 + 8.0, abs=0.2)


def _write_xml(folder, material_xml):
    box = trimesh.creation.box(extents=[4, 4, 3])
    box.apply_translation([10, 0, 1.5])
    box.export(folder / "block.ply", encoding="binary")
    (folder / "scene.xml").write_text(
        f"""<scene version="2.1.0">
  {material_xml}
  <shape type="ply" id="kiosk_1">
    <string name="filename" value="block.ply"/>
    <boolean name="face_normals" value="true"/><ref id="mat-custom" name="bsdf"/></shape>
</scene>"""
    )
    return folder / "scene.xml"


def test_custom_xml_material_needs_a_mapping(tmp_path):
    xml = _write_xml(
        tmp_path,
        '<bsdf type="radio-material" id="mat-custom">'
        '<float name="relative_permittivity" value="3.0"/>'
        '<float name="conductivity" value="0.1"/></bsdf>',
    )
    with pytest.raises(ScenarioError, match=r"material 'custom'.*material_map"):
        build_static_world(_xml_scenario(xml))
    w = build_static_world(
        _xml_scenario(xml, material_map={"custom": "wood"}, class_map={"kiosk": "sign"})
    )
    (o,) = w.objects
    assert (o.class_name, o.material) == ("sign", "wood")
    np.testing.assert_allclose(o.bounds_m, [[8, -2, 0], [12, 2, 3]], atol=1e-5)


def test_missing_xml_file_is_named(tmp_path):
    with pytest.raises(ScenarioError, match="does not exist"):
        build_static_world(_xml_scenario(tmp_path / "nope.xml"))
    with pytest.raises(ValueError, match="unknown built-in Sionna scene 'atlantis'"):
        build_static_world(_xml_scenario("builtin:atlantis"))


def test_an_xml_world_whose_bs_lies_far_outside_it_is_refused():
    from meshtwin.synth.scenario import ScenarioError

    far = _xml_scenario("builtin:simple_street_canyon", bs_position_m=[5000.0, -8.0])
    with pytest.raises(ScenarioError, match=r"world\.bs_position_m: the BS .* lies \d+ m outside"):
        build_static_world(far)
    near = _xml_scenario("builtin:simple_street_canyon", bs_position_m=[0.0, -8.0])
    assert build_static_world(near).objects  # inside: accepted


def test_a_failed_world_leaves_no_folder_that_blocks_the_fixed_rerun(tmp_path):
    from meshtwin.parallel import ClusterConfig
    from meshtwin.synth.generate import generate_scenario
    from meshtwin.synth.scenario import ScenarioError

    far = _xml_scenario("builtin:simple_street_canyon", bs_position_m=[5000.0, -8.0])
    with pytest.raises(ScenarioError):
        generate_scenario(far, tmp_path / "out", cluster=ClusterConfig(workers=1))
    assert not (tmp_path / "out").exists()  # nothing written, nothing fingerprinted
