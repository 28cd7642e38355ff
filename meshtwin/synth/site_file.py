"""What a scenario's ``site.json`` tells the twin: only what an operator of the real site knows
(the nominal BS pose and camera, the codebook model, the receiver's datasheet), never the draws
of the synthetic world (its exact GPS noise)."""

from __future__ import annotations

from meshtwin.constants import GPS_RECEIVER_SIGMA_M
from meshtwin.data.site import Site
from meshtwin.synth.scenario import Scenario

__all__ = ["site_for"]


def site_for(scenario: Scenario) -> Site:
    """The site file of a scenario (what the DeepSense folder's ``site.json`` holds).

    The UE's GPS sigma is the specification of the scenario's receiver class
    (``ue.gps_receiver``, :data:`~meshtwin.constants.GPS_RECEIVER_SIGMA_M`), not the noise the
    generator draws (``ue.gps_noise_m``): a real receiver comes with a datasheet, not with its
    error.
    """
    bs = scenario.bs
    return Site(
        name=scenario.name,
        bs_latitude_deg=bs.latitude_deg,
        bs_longitude_deg=bs.longitude_deg,
        bs_height_m=bs.height_m,
        bs_heading_deg=bs.heading_deg,
        image_width_px=scenario.image.width_px,
        image_height_px=scenario.image.height_px,
        hfov_deg=bs.camera_hfov_deg,
        camera_tilt_deg=bs.camera_tilt_deg,
        camera_roll_deg=bs.camera_roll_deg,
        camera_offset_bs_m=bs.camera_offset_m,
        ue_antenna_height_m=scenario.ue.antenna_height_m,
        ue_gps_sigma_m=GPS_RECEIVER_SIGMA_M[scenario.ue.gps_receiver],
        l2_model=scenario.radio.codebook,
    )
