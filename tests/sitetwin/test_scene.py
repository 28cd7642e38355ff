"""The persistent site scene: editing in each frame's dynamic objects equals rebuilding."""

import numpy as np

from meshtwin.propagation.sionna_mesh import MeshSimConfig, MeshSimulator
from meshtwin.sitetwin import site_twin_for_dataset, twin_for_sample_with_site
from meshtwin.sitetwin.scene import SiteScene


def test_scene_edit_equals_rebuild(tiny_ds):
    site = tiny_ds.site
    st = site_twin_for_dataset(tiny_ds, [0])
    cfg = MeshSimConfig.of(max_depth=1, samples_per_src=2000, diffuse=False)
    scene = SiteScene(st, site.l2, site.l1, cfg)
    for row in (1, 2):  # two frames in a row: the first frame's dynamics are removed again
        twin = twin_for_sample_with_site(tiny_ds, row, st)
        edited = scene.simulate(twin)
        rebuilt = MeshSimulator(twin, site.l2, site.l1, cfg).simulate()
        assert edited.num_paths == rebuilt.num_paths > 0
        assert sorted(edited.path_object) == sorted(rebuilt.path_object)
        np.testing.assert_allclose(
            edited.l2_powers, rebuilt.l2_powers, rtol=1e-3, atol=1e-6 * rebuilt.l2_powers.max()
        )
        assert sorted(scene.rts.names) == sorted(o.name for o in twin.radio_objects())
    assert scene.edits == 2
