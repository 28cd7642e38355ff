"""WGS-84 <-> ENU: analytic cases, round trips and an independent spherical-Earth limit."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from meshtwin.constants import WGS84_A_M
from meshtwin.gps import ecef_to_geodetic, enu_to_latlon, geodetic_to_ecef, latlon_to_enu

REF = (33.42031, -111.92911)  # near DeepSense scenario 31's BS


def test_origin_maps_to_zero():
    np.testing.assert_allclose(latlon_to_enu(*REF, *REF), [0, 0, 0], atol=1e-9)


def test_ecef_of_equator_and_pole():
    np.testing.assert_allclose(geodetic_to_ecef(0.0, 0.0), [WGS84_A_M, 0, 0], atol=1e-9)
    np.testing.assert_allclose(geodetic_to_ecef(90.0, 0.0)[2], 6_356_752.314245, atol=1e-5)


def test_axes_point_east_and_north():
    east = latlon_to_enu(REF[0], REF[1] + 1e-4, *REF)
    north = latlon_to_enu(REF[0] + 1e-4, REF[1], *REF)
    assert east[0] > 9 and abs(east[1]) < 1e-3
    assert north[1] > 11 and abs(north[0]) < 1e-3


def test_metres_per_degree_match_textbook_values():
    # At latitude phi, one degree of longitude spans (pi/180) N cos(phi), one of latitude
    # (pi/180) M with the meridional radius M; check against the closed forms over 1e-5 deg.
    lat = np.radians(REF[0])
    e2 = 6.69437999014e-3
    n = WGS84_A_M / np.sqrt(1 - e2 * np.sin(lat) ** 2)
    m = WGS84_A_M * (1 - e2) / (1 - e2 * np.sin(lat) ** 2) ** 1.5
    d = 1e-5
    e = latlon_to_enu(REF[0], REF[1] + d, *REF)[0]
    nn = latlon_to_enu(REF[0] + d, REF[1], *REF)[1]
    np.testing.assert_allclose(e, np.radians(d) * n * np.cos(lat), rtol=1e-6)
    np.testing.assert_allclose(nn, np.radians(d) * m, rtol=1e-6)


def test_curvature_drop_at_2km():
    enu = latlon_to_enu(REF[0] + 0.018, REF[1], *REF)  # about 2 km north
    d = np.hypot(enu[0], enu[1])
    assert 1900 < d < 2100
    assert enu[2] == pytest.approx(-(d**2) / (2 * 6_371_000.0), rel=0.01)


@settings(max_examples=200, deadline=None)
@given(
    de=st.floats(-2000, 2000),
    dn=st.floats(-2000, 2000),
    up=st.floats(-50, 50),
    lat0=st.floats(-80, 80),
    lon0=st.floats(-179, 179),
)
def test_round_trip_better_than_1mm_within_2km(de, dn, up, lat0, lon0):
    lat, lon, h = enu_to_latlon([de, dn, up], lat0, lon0)
    back = latlon_to_enu(lat, lon, lat0, lon0, height_m=h)
    assert np.linalg.norm(back - [de, dn, up]) < 1e-3
    # and the other way, through lat/lon
    enu = latlon_to_enu(lat, lon, lat0, lon0, height_m=h)
    lat2, lon2, _ = enu_to_latlon(enu, lat0, lon0)
    assert abs(lat2 - lat) < 1e-10 and abs(lon2 - lon) < 1e-10


def test_two_column_enu_lies_at_reference_height():
    pts = np.array([[100.0, -250.0], [1500.0, 1200.0]])
    lat, lon, h = enu_to_latlon(pts, *REF, ref_height_m=350.0)
    np.testing.assert_allclose(h, 350.0, atol=1e-6)
    back = latlon_to_enu(lat, lon, *REF, height_m=h, ref_height_m=350.0)
    np.testing.assert_allclose(back[:, :2], pts, atol=1e-6)


def test_vectorised_shapes():
    lat = np.full((4, 5), REF[0]) + np.linspace(0, 1e-3, 20).reshape(4, 5)
    enu = latlon_to_enu(lat, np.full((4, 5), REF[1]), *REF)
    assert enu.shape == (4, 5, 3)
    lat2, _, _ = ecef_to_geodetic(geodetic_to_ecef(lat, REF[1]))
    np.testing.assert_allclose(lat2, lat, atol=1e-12)


@pytest.mark.parametrize(
    ("lat", "lon", "match"),
    [(91.0, 0.0, "latitude"), (np.nan, 0.0, "finite"), (0.0, 400.0, "longitude")],
)
def test_bad_coordinates_are_named(lat, lon, match):
    with pytest.raises(ValueError, match=match):
        latlon_to_enu(lat, lon, *REF)


def test_bad_enu_shape():
    with pytest.raises(ValueError, match=r"\(\.\.\., 2\) or \(\.\.\., 3\)"):
        enu_to_latlon(np.zeros((3, 4)), *REF)
