"""The material and class tables are complete and physically sane."""

import pytest

from meshtwin.classes import CLASS_COLOURS, CLASS_IDS, CLASSES, class_id
from meshtwin.materials import CLASS_MATERIAL, MATERIALS, RadioMaterialSpec, material_for_class


def test_every_class_has_a_material_and_a_colour():
    assert set(CLASS_MATERIAL) == set(CLASSES)
    assert set(CLASS_MATERIAL.values()) <= set(MATERIALS)
    assert set(CLASS_COLOURS) == set(CLASSES)
    assert [CLASS_IDS[c] for c in CLASSES] == list(range(len(CLASSES)))
    assert CLASSES[0] == "none"


def test_itu_values_at_60ghz_match_sionna():
    # Sionna RT 2.2's ITU materials at 60 GHz (docs/notes/sionna-rt-2.2-on-cpu.md §2)
    for name, eps, sigma in [
        ("concrete", 5.24, 1.14),
        ("glass", 6.31, 0.867),
        ("wood", 1.99, 0.378),
    ]:
        assert MATERIALS[name].relative_permittivity == pytest.approx(eps)
        assert MATERIALS[name].conductivity_s_per_m == pytest.approx(sigma, rel=5e-3)


def test_paper_classes_map_as_issue_says():
    assert material_for_class("car").name == "metal"
    assert material_for_class("pole").name == "metal"
    assert material_for_class("tree").name == "vegetation"
    assert material_for_class("ground").name == "asphalt"
    assert material_for_class("person").name == "body"
    with pytest.raises(ValueError, match="unknown class 'dog'"):
        material_for_class("dog")
    with pytest.raises(ValueError, match="unknown class"):
        class_id("dog")


def test_bad_material_values_are_rejected():
    with pytest.raises(ValueError, match="relative_permittivity"):
        RadioMaterialSpec("x", 0.5, 0.0, 0.0, 0.0, 0.1, "test")
    with pytest.raises(ValueError, match="scattering_coefficient"):
        RadioMaterialSpec("x", 2.0, 0.0, 1.5, 0.0, 0.1, "test")
