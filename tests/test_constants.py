"""The design's fixed numbers, so that an accidental edit fails loudly."""

import pytest

from meshtwin import constants as c


def test_design_values():
    assert c.CARRIER_FREQUENCY_HZ == 60e9
    assert c.WAVELENGTH_M == pytest.approx(4.99654e-3, rel=1e-5)
    assert (c.NUM_ANTENNAS, c.ELEMENT_SPACING_WAVELENGTHS) == (16, 0.5)
    assert (c.IMAGE_WIDTH_PX, c.IMAGE_HEIGHT_PX, c.CAMERA_HFOV_DEG) == (960, 540, 110.0)
    assert (c.ALPHA_HW_DEG, c.PROFILE_TOP_K) == (10.0, 16)
    assert (c.NUM_L2_BEAMS, c.NUM_L1_BEAMS, c.CODEBOOK_SPAN_DEG) == (64, 6, (-50.0, 50.0))
    assert (c.NUM_ANGLE_BINS, c.ANGLE_GRID_START_DEG, c.ANGLE_BIN_WIDTH_DEG) == (180, -90.0, 1.0)
    assert dict(c.REFLECTANCE_BY_CLASS) == {"tree": 0.3, "car": 1.0, "pole": 0.6}
    assert (c.DBA_MAX_K, c.DBA_DELTA) == (3, 5)


def test_reflectance_table_is_read_only():
    with pytest.raises(TypeError):
        c.REFLECTANCE_BY_CLASS["car"] = 0.5  # type: ignore[index]
