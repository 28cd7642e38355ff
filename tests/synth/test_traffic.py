"""Passes and moving objects: coverage, sampling rate, view span, purity."""

import itertools

import numpy as np

from meshtwin.camera import BSPose
from meshtwin.synth.scenario import scenario_from_dict
from meshtwin.synth.traffic import PARK_POSITION_M, dynamic_pool, pass_plans, placements
from meshtwin.synth.world import build_static_world

from .conftest import TINY


def _setup(**changes):
    s = scenario_from_dict({**TINY, "num_samples": 150, **changes})
    w = build_static_world(s)
    pool = dynamic_pool(s)
    return s, w, pool, pass_plans(s, w, pool)


def test_passes_cover_all_samples_in_order():
    s, _, _, plans = _setup()
    assert plans[0].start == 0
    for a, b in itertools.pairwise(plans):
        assert b.start == a.start + a.count
        assert b.seq_index == a.seq_index + 1
    assert plans[-1].start + plans[-1].count == s.num_samples


def test_ue_crosses_the_view_at_the_sample_rate():
    s, w, pool, plans = _setup()
    bs = BSPose([0.0, 0.0, s.bs.height_m], s.bs.heading_deg)
    plan = plans[0]
    ue = [
        next(p.base_centre_m for p in placements(s, w, pool, plans, i)[0] if p.name == "ue")
        for i in range(plan.start, plan.start + plan.count)
    ]
    ue = np.array(ue)
    steps = np.linalg.norm(np.diff(ue, axis=0), axis=1)
    np.testing.assert_allclose(steps, 8.0 / s.ue.sample_rate_hz, rtol=1e-9)  # 8 m/s at 10 Hz
    az = bs.azimuth_deg(ue)
    assert np.max(np.abs(az)) <= s.ue.max_azimuth_deg + 1e-6
    assert np.ptp(az) > 1.9 * s.ue.max_azimuth_deg  # crosses the view
    assert np.all(np.diff(np.sign(np.diff(az))) == 0)  # monotonic


def test_placements_are_pure_and_unused_objects_are_parked():
    s, w, pool, plans = _setup()
    a, ta = placements(s, w, pool, plans, 42)
    b, tb = placements(s, w, pool, plans, 42)
    assert ta == tb
    for p, q in zip(a, b, strict=True):
        np.testing.assert_array_equal(p.base_centre_m, q.base_centre_m)
    parked = [p for p in a if not p.active]
    assert parked and all(np.array_equal(p.base_centre_m, PARK_POSITION_M) for p in parked)
    # a fresh plan of the same scenario gives the same sample
    _, _, _, plans2 = _setup()
    c, _ = placements(s, w, pool, plans2, 42)
    for p, q in zip(a, c, strict=True):
        np.testing.assert_array_equal(p.base_centre_m, q.base_centre_m)
