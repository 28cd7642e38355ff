"""The mesh mode's per-path labels (kind letters, first object hit), vectorised over the paths,
against a plain per-path loop."""

import numpy as np

from meshtwin._rt import (
    DIFFRACTION,
    DIFFUSE,
    INTERACTION_NONE,
    SPECULAR,
    first_objects,
    path_kind,
    path_kinds,
)


def test_path_kinds_spell_each_row_as_path_kind_does():
    rng = np.random.default_rng(3)
    flags = rng.choice([INTERACTION_NONE, SPECULAR, DIFFUSE, DIFFRACTION], size=(500, 3))
    assert path_kinds(flags) == tuple(path_kind(f) for f in flags)
    assert path_kinds(np.array([[SPECULAR, DIFFRACTION], [0, 0]])) == ("RD", "LoS")
    assert path_kinds(np.zeros((0, 2), dtype=int)) == ()
    assert path_kinds(np.zeros((2, 0), dtype=int)) == ("LoS", "LoS")  # max_depth 0


def test_first_objects_name_the_first_object_hit():
    rng = np.random.default_rng(4)
    names = ["ground", "building_1", "car_2"]
    objects = rng.integers(-1, len(names), size=(400, 3))
    want = tuple(next((names[k] for k in row if k >= 0), "") for row in objects)
    assert first_objects(objects, names) == want
    assert first_objects(np.array([[-1, 2], [-1, -1]]), names) == ("car_2", "")
    assert first_objects(np.zeros((0, 2), dtype=int), names) == ()
    assert first_objects(np.zeros((3, 0), dtype=int), names) == ("", "", "")
