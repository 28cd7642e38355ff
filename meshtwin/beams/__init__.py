"""Beams: the BS array, its L1/L2 codebooks and patterns, and the paper's profile equations."""

from meshtwin.beams.array import angle_grid_deg, element_gain, steering_vector
from meshtwin.beams.codebook import (
    Codebook,
    array_patterns,
    l1_codebook,
    l1_refinement,
    l2_codebook,
    load_patterns,
    pattern_at,
    save_patterns,
)
from meshtwin.beams.hardware import deepsense_l2_codebook, fit_weights
from meshtwin.beams.profile import profile_to_beam_powers, reconstruct_profile, unit_peak

__all__ = [
    "Codebook",
    "angle_grid_deg",
    "array_patterns",
    "deepsense_l2_codebook",
    "element_gain",
    "fit_weights",
    "l1_codebook",
    "l1_refinement",
    "l2_codebook",
    "load_patterns",
    "pattern_at",
    "profile_to_beam_powers",
    "reconstruct_profile",
    "save_patterns",
    "steering_vector",
    "unit_peak",
]
