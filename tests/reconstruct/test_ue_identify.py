"""UE identification (meshtwin.reconstruct.ue_identify): which vehicle near the fix is the UE."""

import numpy as np

from meshtwin.reconstruct.ue_identify import identify_ue, ue_ray_gate_m


def test_ue_identification_ranks_by_position_estimate_not_nearest_point():
    # the UE's car at 15-17 m ahead of the camera; a van in the nearer lane, whose roof edge a
    # fix 1.3 m short of the UE's antenna comes nearer to than the UE's own visible side
    eye = np.array([0.0, 0.0, 6.0])
    own = np.array([[15.1, y, z] for y in np.linspace(-2.2, 2.2, 23) for z in (0.5, 1.0, 1.4)])
    van_xz = [(11.0, 0.5), (11.0, 1.5), (11.0, 2.5), (12.0, 2.6), (13.0, 2.6)]
    van = np.array([[x, y, z] for y in np.linspace(-1.0, 5.0, 31) for x, z in van_xz])
    fix = np.array([13.8, 0.5, 1.6])
    pts = {1: van, 2: own}
    assert identify_ue(pts, fix)[0] == 1  # the nearest point is the van's
    # both middle rays pass the gate (1.8 and 0.5 m off); at their points' ranges, the along-ray
    # part weighted by a half, the van's misses the fix by 2.1 m, the car's by 0.8 m
    gate = ue_ray_gate_m(1.0)
    assert identify_ue(pts, fix, eye, ray_gate_m=gate)[0] == 2
    # the given middle rays replace the extents' middles: a car ray moved 3 m aside fails the gate
    shifted = {2: np.array([13.8, 3.5, 1.6])}
    assert identify_ue(pts, fix, eye, ray_gate_m=gate, on_ray_m=shifted)[0] == 1
