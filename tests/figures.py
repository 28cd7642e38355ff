"""Shared by the tests that write figures: check a PNG for content, not only for its size."""

import numpy as np


def assert_figure(path, min_colours: int = 8, ink: tuple[float, float] = (0.02, 0.95)):
    """A figure with content: a readable PNG, at least ``min_colours`` distinct colours, and a
    share of non-background pixels (those unlike the corner pixel) within ``ink`` -- an empty
    axes frame, a blank canvas or one solid fill fails."""
    from PIL import Image

    with Image.open(path) as im:
        assert im.format == "PNG", path
        rgb = np.asarray(im.convert("RGB"), dtype=np.int16)
    assert min(rgb.shape[:2]) >= 100, (path, rgb.shape)
    colours = np.unique(rgb.reshape(-1, 3), axis=0)
    assert len(colours) >= min_colours, (path, len(colours))
    background = rgb[0, 0]
    share = float(np.mean(np.any(np.abs(rgb - background) > 24, axis=2)))
    assert ink[0] <= share <= ink[1], (path, share)
