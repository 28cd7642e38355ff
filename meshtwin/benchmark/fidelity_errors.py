"""Ladder rows that remove one deployment error at a time: what each error source costs.

A dataset generated with a scenario's ``errors`` section (:mod:`meshtwin.synth.deployment`)
simulates an installed site that differs from its nominal ``site.json``; the true values are in
the ground-truth sidecar ``ground_truth/deployment.json``. Each row here builds the benchmark's
``dt_mesh`` twin (``noisy_mild+all``: every completion step, the recall and the track fit) on
the nominal site corrected by the TRUE value of one source. They are diagnosis rows: they read
the sidecar, which no method does.

=====================================  ===========================================================
``noisy_mild+all+true_heading``        the installed BS heading (the array and the camera with it)
``noisy_mild+all+true_camera``         the camera's true yaw and pitch against the array
``noisy_mild+all+true_lens``           the lens's true distortion (images and perceptions moved
                                       onto the pinhole grid, :mod:`meshtwin.perception.undistort`)
``noisy_mild+all+true_lag``            the GPS fixes' true fixed lag (the per-fix jitter remains)
``noisy_mild+all+true_codebook``       the hardware's true beams (steering offsets, gain ripple)
                                       in the twin's beam powers
``noisy_mild+all+true_site``           all five together
``noisy_mild+all+true_site+exact_gps`` all five and an error-free GPS fix (no noise, lag or
                                       jitter): no deployment error left, only the perception's
``gps_los_track+true_site``            GPS-LoS at the track fit with the true heading, lag and
                                       codebook (its camera is unused)
=====================================  ===========================================================

The GPS noise alone is ``noisy_mild+all+exact_gps`` of the main ladder (an error-free fix with
every other error in place). A row whose source has no error in the dataset (no sidecar, or a
zero value) is skipped, with the reason recorded: it would repeat ``noisy_mild+all``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from meshtwin.benchmark.fidelity import (
    RowSkipped,
    dt_mesh_row,
    register_row,
    steer_at_fixes,
    track_fixes,
)

__all__ = ["ERROR_SOURCES", "true_codebook", "true_site"]

#: The deployment error sources a row can remove, in the order of the rows.
ERROR_SOURCES = ("heading", "camera", "lens", "lag", "codebook")


def _present(truth, source: str) -> bool:
    """Whether the world has an error of this source."""
    if source == "heading":
        return truth.heading_offset_deg != 0.0
    if source == "camera":
        return truth.camera_yaw_deg != 0.0 or truth.camera_pitch_deg != 0.0
    if source == "lens":
        return truth.lens_distortion != 0.0
    if source == "lag":
        return truth.gps_lag_s != 0.0
    return bool(truth.beam_steering_offset_deg.any() or truth.beam_gain_db.any())


def true_site(site, truth, sources):
    """The nominal site corrected by the true values of some error sources.

    Parameters
    ----------
    site : meshtwin.data.Site
        The nominal site (``site.json``).
    truth : meshtwin.synth.deployment.DeploymentTruth
        The world's deployment errors.
    sources : iterable of str
        Of :data:`ERROR_SOURCES` (``codebook`` changes no site key: see :func:`true_codebook`).

    Returns
    -------
    meshtwin.data.Site
    """
    from meshtwin.synth.deployment import installed_heading_deg

    sources = set(sources)
    unknown = sources - set(ERROR_SOURCES)
    if unknown:
        raise ValueError(f"true_site: unknown error sources {sorted(unknown)}; {ERROR_SOURCES}")
    fields = {}
    if "heading" in sources:
        fields["bs_heading_deg"] = installed_heading_deg(site.bs_heading_deg, truth)
    if "camera" in sources:
        fields["camera_yaw_deg"] = site.camera_yaw_deg + truth.camera_yaw_deg
        fields["camera_tilt_deg"] = site.camera_tilt_deg + truth.camera_pitch_deg
    if "lens" in sources:
        fields["camera_lens_distortion"] = truth.lens_distortion
    if "lag" in sources:
        fields["ue_gps_lag_s"] = truth.gps_lag_s
    return dataclasses.replace(site, **fields)


def true_codebook(site, truth):
    """The hardware's true L2 codebook: the site's model beams with the world's per-beam
    steering offsets and gain ripple (:func:`meshtwin.synth.deployment.installed_weights`).

    Returns
    -------
    meshtwin.beams.Codebook
        Patterns shape (num_beams, 180), weights (num_beams, num_antennas).
    """
    from meshtwin.beams.codebook import Codebook, array_patterns
    from meshtwin.synth.deployment import installed_weights

    l2 = site.l2
    w = installed_weights(
        l2.weights, l2.steering_deg, truth, site.num_antennas, site.spacing_wavelengths
    )
    patterns = array_patterns(w, site.spacing_wavelengths, site.element_pattern)
    return Codebook(l2.name, l2.steering_deg, patterns, w)


def _truth(ctx, sources):
    """The dataset's deployment truth (cached), or :class:`RowSkipped` when none of the
    sources has an error in it."""
    from meshtwin.synth.deployment import TRUTH_FILE, read_truth

    if "deployment_truth" not in ctx.cache:
        ctx.cache["deployment_truth"] = read_truth(ctx.ds.root)
    truth = ctx.cache["deployment_truth"]
    if truth is None:
        raise RowSkipped("the dataset has no deployment-error sidecar (" + TRUTH_FILE + ")")
    if not any(_present(truth, s) for s in sources):
        raise RowSkipped(f"the dataset has no {' or '.join(sources)} error")
    return truth


def _corrected(ctx, sources):
    """(context on the corrected site, the true L2 codebook or None)."""
    truth = _truth(ctx, sources)
    site = true_site(ctx.ds.site, truth, sources)
    sub = dataclasses.replace(ctx, ds=dataclasses.replace(ctx.ds, site=site))
    return sub, (true_codebook(site, truth) if "codebook" in sources else None)


def _twin_row(sources, exact_gps: bool = False):
    def row(ctx, rows: NDArray) -> NDArray:
        sub, l2 = _corrected(ctx, sources)
        return dt_mesh_row(exact_gps=exact_gps, l2=l2)(sub, rows)

    return row


_previous = "noisy_mild+all+exact_gps"
for _name, _fn in [
    *((f"noisy_mild+all+true_{s}", _twin_row((s,))) for s in ERROR_SOURCES),
    ("noisy_mild+all+true_site", _twin_row(ERROR_SOURCES)),
    ("noisy_mild+all+true_site+exact_gps", _twin_row(ERROR_SOURCES, exact_gps=True)),
]:
    register_row(_name, after=_previous)(_fn)
    _previous = _name


@register_row("gps_los_track+true_site", after="gps_los_track")
def _gps_los_track_true_site(ctx, rows: NDArray) -> NDArray:
    from meshtwin.ue_track import track_for_row

    sub, l2 = _corrected(ctx, ("heading", "lag", "codebook"))
    n = track_fixes()
    fixes = np.stack([track_for_row(sub.ds, int(r), n)[0] for r in rows])
    return steer_at_fixes(sub, fixes, l2)
