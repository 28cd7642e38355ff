"""A persistent ray-tracing scene of a site twin: each frame edits it instead of rebuilding it.

:class:`SiteScene` builds the Sionna RT scene of the site twin's static objects once. For each
frame's twin (from :func:`meshtwin.sitetwin.combine.twin_with_site` on the same site twin), it
removes the previous frame's dynamic objects and any static object the frame's twin left out,
inserts the frame's dynamic objects (one scene edit), and returns a
:class:`meshtwin.propagation.sionna_mesh.MeshSimulator` on the edited scene. The paths are those
of a scene rebuilt from the frame's twin (tested on a sample); only the scene construction is
saved. Per-class materials and gains (``class_materials``, ``class_gain_db``) are not supported.
"""

from __future__ import annotations

import numpy as np

from meshtwin import _rt
from meshtwin.propagation.sionna_mesh import MeshSimConfig, MeshSimulator

__all__ = ["SiteScene"]


class _EditedSceneSimulator(MeshSimulator):
    """A :class:`MeshSimulator` on a scene that already holds the twin's radio objects."""

    def __init__(self, twin, rts, objects, l2, l1, config):
        if l2.weights is None or l1.weights is None:
            raise ValueError("the mesh mode needs codebooks with weights (not only patterns)")
        self.twin = twin
        self.l2, self.l1 = l2, l1
        self.config = config or MeshSimConfig()
        self.objects = objects
        self.rts = rts
        self.object_gain = np.ones(len(objects) + 1)


class SiteScene:
    """The Sionna RT scene of a site twin's static objects, edited per frame.

    Parameters
    ----------
    site_twin : meshtwin.sitetwin.site_twin.SiteTwin
    l2, l1 : Codebook
        Codebooks with weights.
    config : MeshSimConfig, optional

    Attributes
    ----------
    edits : int
        Frames simulated so far (scene edits).
    """

    def __init__(self, site_twin, l2, l1, config: MeshSimConfig | None = None):
        if l2.weights is None or l1.weights is None:
            raise ValueError("the mesh mode needs codebooks with weights (not only patterns)")
        self.site_twin = site_twin
        self.l2, self.l1 = l2, l1
        self.config = config or MeshSimConfig()
        objects = site_twin.twin.radio_objects()
        self._static = {o.name: o for o in objects}
        self._objects = {o.name: o for o in objects}
        self.rts = _rt.build_rt_scene(objects, num_antennas=l2.weights.shape[1])
        self.edits = 0

    def _is_static(self, o) -> bool:
        s = self._static.get(o.name)
        return (
            s is not None
            and s.material == o.material
            and np.array_equal(s.vertices_m, o.vertices_m)
            and np.array_equal(s.faces, o.faces)
        )

    def simulator(self, twin) -> MeshSimulator:
        """Edit the scene to hold exactly the radio objects of ``twin``; a simulator on it.

        Parameters
        ----------
        twin : DigitalTwin
            A frame's twin combined with this scene's site twin.

        Returns
        -------
        MeshSimulator
            Valid until the next call (the scene is shared).
        """
        wanted = {o.name: o for o in twin.radio_objects()}
        keep = {n for n, o in wanted.items() if n in self._objects and self._is_static(o)}
        remove = [n for n in self.rts.names if n not in keep]
        add = [o for n, o in wanted.items() if n not in keep]
        self.rts = _rt.edit_rt_scene(self.rts, add=add, remove=remove)
        self._objects = wanted
        self.edits += 1
        objects = [wanted[n] for n in self.rts.names]
        return _EditedSceneSimulator(twin, self.rts, objects, self.l2, self.l1, self.config)

    def simulate(self, twin):
        """:meth:`simulator` then its ``simulate()`` at the twin's UE: a SimulationResult."""
        return self.simulator(twin).simulate()
