"""Physical and system constants: the one home for numbers with units and sources.

Sources are abbreviated as follows:

* [paper]  "Vision-Assisted Digital Twin Creation for mmWave Beam Management",
  Sections II-III.
* [DS6G]   DeepSense 6G scenarios 31-34 and the 2022 multi-modal beam prediction challenge
  (``docs/notes/deepsense6g-format.md``).
* [NIMA]   NIMA TR8350.2, "World Geodetic System 1984", 3rd ed. (2000), Table 3.1.
* [38.901] 3GPP TR 38.901 V17.0.0, Table 7.3-1 (antenna element radiation pattern).
* [DSM]    DeepSense 6G testbed codebook measurements (anechoic chamber, 60 GHz, 64 beams);
           see docs/codebook.md for how the published values were read.
* [SI]     SI brochure, 9th ed. (2019): exact defining constant.
* [TV]     torchvision ImageNet classification references (``transforms.Normalize``), the
  input normalisation of ImageNet-pretrained networks.
* [EU]     Council Directive 96/53/EC (weights and dimensions of road vehicles in the EU), Annex I
  §1: maximum width 2.55 m, maximum height 4.00 m, maximum length 12.00 m (rigid motor vehicle).
* [OEM]    Manufacturers' published exterior dimensions (length x width without mirrors x height):
  VW Golf 8 4.28 x 1.79 x 1.46 m, Toyota Camry XV70 4.89 x 1.84 x 1.45 m; large panel vans
  (Ford Transit, Mercedes-Benz Sprinter, medium wheelbase and roof) about 5.5-6.0 x 2.0-2.1 x
  2.3-2.7 m; 12 m single-deck city buses (Mercedes-Benz Citaro, MAN Lion's City 12) 12.0-12.1 x
  2.55 x 3.0-3.3 m.
"""

from __future__ import annotations

from types import MappingProxyType

# --- Radio --------------------------------------------------------------------------------------

#: Speed of light in vacuum [m/s]. [SI]
SPEED_OF_LIGHT_M_S: float = 299_792_458.0

#: Carrier frequency [Hz]: DeepSense 6G testbed 5 operates at 60 GHz. [paper, DS6G]
CARRIER_FREQUENCY_HZ: float = 60e9

#: Carrier wavelength [m] (about 5.0 mm).
WAVELENGTH_M: float = SPEED_OF_LIGHT_M_S / CARRIER_FREQUENCY_HZ

#: Bandwidth over which the receiver measures beam power [Hz] (the synthetic scenarios'
#: ``radio.bandwidth_hz``; the twin's mesh mode averages its beam powers over it).
MEASUREMENT_BANDWIDTH_HZ: float = 100e6

#: Frequencies across the measured band that wideband beam powers average over (enough to average
#: out multipath notches for delay spreads of tens of ns at 100 MHz: 3.1 MHz apart).
MEASUREMENT_SUBCARRIERS: int = 32

# --- Antenna array ------------------------------------------------------------------------------

#: Number of elements of the BS uniform linear array. [paper: "16-element ULA"]
NUM_ANTENNAS: int = 16

#: Element spacing of the ULA [wavelengths]: half-wavelength. [paper]
ELEMENT_SPACING_WAVELENGTHS: float = 0.5

#: Half-power beamwidth of the element's horizontal pattern [deg]. [38.901]
ELEMENT_HPBW_DEG: float = 65.0

#: Maximum attenuation (front-to-back floor) of the element pattern [dB]. [38.901]
ELEMENT_MAX_ATTENUATION_DB: float = 30.0

#: Maximum directional gain of the element [dBi]. [38.901]
ELEMENT_MAX_GAIN_DBI: float = 8.0

# --- Codebooks ----------------------------------------------------------------------------------

#: Number of narrow (L2) beams. [paper, DS6G]
NUM_L2_BEAMS: int = 64

#: Number of wide (L1) beams. [paper: "a CB with size 6 covering the same angular domain"]
NUM_L1_BEAMS: int = 6

#: Angular span of the codebooks' steering directions [deg], (min, max). [paper: -50..50 deg]
CODEBOOK_SPAN_DEG: tuple[float, float] = (-50.0, 50.0)

#: Active elements of the sub-array that forms each L1 beam (see :mod:`meshtwin.beams.codebook`).
#: 4 elements give a 26 deg broadside half-power beamwidth (0.886 * 2 / 4 rad): the array factors of
#: adjacent L1 beams, 16.7 deg apart, cross 1.2 dB below their peaks, so the 6 beams cover the span.
L1_SUBARRAY_ELEMENTS: int = 4

#: L2 codebook models a site or scenario can name: ``"deepsense"`` (shaped like the testbed's
#: measured codebook, the default) and ``"3gpp"`` (uniform-weight beams, 3GPP element pattern).
L2_CODEBOOK_MODELS: tuple[str, ...] = ("deepsense", "3gpp")

# --- DeepSense-like L2 codebook (meshtwin.beams.hardware) -------------------------------------
# Read from public anechoic-chamber measurements of the DeepSense 6G testbed's built-in 64-beam
# codebook (16-element 60 GHz phased array, Testbed 1; the scenarios 31-34 testbed uses the same
# array family), values read as power. [DSM] How they were read: docs/codebook.md.

#: Steering span of beams 1..62 (0-based; beams 0 and 63 are degenerate) [deg], (min, max), in
#: the measurement frame; its offset of about 4 deg to the array frame is not corrected. [DSM]
DEEPSENSE_STEERING_SPAN_DEG: tuple[float, float] = (-49.0, 35.0)

#: Half-power beamwidth of the beams at the centre of the span [deg]. [DSM: 9-10 deg]
DEEPSENSE_CENTRE_HPBW_DEG: float = 9.5

#: Half-power beamwidth of the outermost regular beams [deg]. [DSM: 24-28 deg]
DEEPSENSE_EDGE_HPBW_DEG: float = 26.0

#: Peak-gain roll-off from the centre of the span to its ends [dB]. [DSM: within about 2 dB]
DEEPSENSE_PEAK_ROLLOFF_DB: float = 2.0

#: Peak gains of the two degenerate edge beams (0-based 0 and 63) relative to the best beam [dB].
#: [DSM: 8.6 and 10.8 dB below the best, no clean main lobe]
DEEPSENSE_EDGE_BEAM_PEAKS_DB: tuple[float, float] = (-8.6, -10.8)

#: Seed of the degenerate edge beams' fixed pseudo-random phases (any fixed value; a constant so
#: every run builds the same codebook).
DEEPSENSE_EDGE_BEAM_SEED: int = 64

# --- Angular grid -------------------------------------------------------------------------------

#: Number of one-degree azimuth bins of the angular power profile. [paper: N_angles = 180]
NUM_ANGLE_BINS: int = 180

#: Azimuth of the first bin [deg]: alpha_j = ANGLE_GRID_START_DEG + j * ANGLE_BIN_WIDTH_DEG.
ANGLE_GRID_START_DEG: float = -90.0

#: Width of one azimuth bin [deg]. [paper: "spatial sampling of 1 deg"]
ANGLE_BIN_WIDTH_DEG: float = 1.0

#: Receiver angular resolution alpha_HW of s(alpha) = sinc(alpha / alpha_HW) [deg]. [paper, Alg. 1]
ALPHA_HW_DEG: float = 10.0

#: Number of strongest beams combined by the profile reconstruction (Eq. 1). [paper: K = 16]
PROFILE_TOP_K: int = 16

# --- UE -----------------------------------------------------------------------------------------

#: Default UE antenna height above the ground [m]: a roof-mounted antenna on a car, as in
#: DeepSense 6G's testbed (the transmitter rides on the vehicle's roof).
UE_ANTENNA_HEIGHT_M: float = 1.6

#: Default standard deviation of the UE's GPS fix per horizontal axis [m] when the site file does
#: not give it: a consumer GNSS receiver in open sky (about 0.5 m per axis, 0.7 m horizontal RMS).
#: The twin scales its UE identification gate with it (:mod:`meshtwin.reconstruct.build`).
UE_GPS_SIGMA_M: float = 0.5

#: The per-axis GPS sigma [m] a site file states for each receiver class: a specification, what
#: an operator knows from a datasheet, not the error a scenario draws. ``consumer``: a single-
#: frequency consumer GNSS receiver in open sky (:data:`UE_GPS_SIGMA_M`). ``dgps``: a
#: differential receiver (code DGPS with carrier smoothing, or RTK float), decimetre class, as
#: the DeepSense testbed's UE carries (the paper: "DGPS").
GPS_RECEIVER_SIGMA_M: MappingProxyType[str, float] = MappingProxyType(
    {"consumer": UE_GPS_SIGMA_M, "dgps": 0.1}
)

#: Acceleration [m/s^2] the UE's track fit is designed for: passenger cars in urban traffic at
#: 30-50 km/h accelerate at about 1 m/s^2 (P. S. Bokare, A. K. Maurya, "Acceleration-deceleration
#: behaviour of various vehicle types", Transportation Research Procedia 25, 2017: the cars'
#: acceleration falls from about 2.5 m/s^2 at a standstill to about 1 m/s^2 above 30 km/h).
UE_TRACK_DESIGN_ACCEL_MPS2: float = 1.0

#: GPS fix rate [Hz] the default track window is derived for: DeepSense 6G records about 10
#: samples per second, each with its fix.
UE_TRACK_DESIGN_RATE_HZ: float = 10.0

#: The UE's position is fitted (constant velocity, :mod:`meshtwin.ue_track`) through at most
#: this many latest GPS fixes of its pass (the benchmark's ``dt_mesh``). Derived, not tuned: it is
#: :func:`meshtwin.ue_track.track_window_fixes` for the default receiver's
#: :data:`UE_GPS_SIGMA_M`, :data:`UE_TRACK_DESIGN_RATE_HZ` and
#: :data:`UE_TRACK_DESIGN_ACCEL_MPS2`: the window whose expected squared error (the fit's noise,
#: which falls with more fixes, plus the bias of a straight line through an accelerating car,
#: which grows with the window's length squared) is least. 15 fixes: 1.4 s at 10 Hz.
#: ``tests/test_ue_track.py`` checks that the function gives this value. (Until 0.1.x+1 it was
#: 20, chosen from distances to the true UE on the benchmark's test samples, in a synthetic
#: world whose cars never accelerate.)
UE_TRACK_FIXES: int = 15

#: A track fit needs this many fixes (with fewer the newest fix is used as it is).
UE_TRACK_MIN_FIXES: int = 3

#: A GPS fix of the track whose horizontal distance from a robust (Theil-Sen) line through the
#: window exceeds this many of the receiver's per-axis sigmas is rejected as an outlier (a
#: multipath jump, a glitch) before the least-squares fit. For Gaussian fix errors the distance
#: is Rayleigh distributed: P(r > 5 sigma) = exp(-12.5) = 3.7e-6, so an honest fix is rejected
#: about once in 18 000 windows of 15 fixes.
UE_TRACK_OUTLIER_SIGMAS: float = 5.0

#: The fitted direction of motion orients the UE's car only when its one-sigma uncertainty is
#: at most this [deg]; else the car lies along the street (across the boresight). Reasoning, not
#: a fit to test samples: the fallback, the street's axis, is itself uncertain by a few degrees
#: (a car's yaw in its lane, lane changes of about 3-5 deg), so a fitted direction is worth
#: taking only where it is at least as certain; and at 3 deg a 4.5 m car's ends move by
#: 0.12 m across, a quarter of a consumer fix's sigma. (Earlier releases also measured it on
#: the benchmark's test samples; it is kept at the reasoned value, not re-tuned.)
UE_HEADING_MAX_SIGMA_DEG: float = 3.0

#: Classes the UE's own vehicle can have: the UE rides a passenger car (the DeepSense testbed's
#: transmitter sits on a car's roof); a van is accepted for a mislabelled car. The twin matches
#: the GPS fix only to objects of these classes, so a bus or pole beside the fix is never taken
#: for the UE (and dropped from the radio scene).
UE_VEHICLE_CLASSES: tuple[str, ...] = ("car", "van")

# --- Camera -------------------------------------------------------------------------------------

#: Camera image width [px]. [paper, DS6G]
IMAGE_WIDTH_PX: int = 960

#: Camera image height [px]. [paper, DS6G]
IMAGE_HEIGHT_PX: int = 540

#: Camera horizontal field of view [deg]. [paper; not confirmed by a public DeepSense file]
CAMERA_HFOV_DEG: float = 110.0

#: Largest magnitude of a lens's division-model coefficient (site key ``camera.lens_distortion``,
#: scenario key ``errors.lens_distortion``; :func:`meshtwin.camera.undistort_division`). At
#: 0.5 a 110-deg camera's corner moves by about half its radius: wider than any rectilinear lens
#: a site would mount, narrow enough to catch a coefficient given in other units.
MAX_LENS_DISTORTION: float = 0.5

#: Largest magnitude of an L2 beam's steering offset from its model [deg] (site key
#: ``codebook.l2.steering_offsets_deg``): the measured codebook's frame sits about 4 deg off its
#: model [DSM]; 10 deg is seven beam spacings (1.3 deg), beyond which a beam is no longer its
#: model beam steered.
MAX_BEAM_OFFSET_DEG: float = 10.0

#: Largest magnitude of an L2 beam's gain offset from its model [dB] (site key
#: ``codebook.l2.gain_offsets_db``): the measured codebook's peak gains scatter by about
#: +-1 dB and its edge beams sit 8.6 and 10.8 dB below the best [DSM]; 20 dB bounds both.
MAX_BEAM_GAIN_OFFSET_DB: float = 20.0

# --- Image normalisation ------------------------------------------------------------------------

#: ImageNet channel mean (R, G, B) of images scaled to [0, 1] (dimensionless). The usual input
#: normalisation (pixel / 255 - mean) / std of ImageNet-pretrained networks: Depth Anything V2,
#: PixelFormer, most segmenters, ResNets; SAM uses the same on 0-255. [TV]
IMAGENET_MEAN: tuple[float, float, float] = (0.485, 0.456, 0.406)

#: ImageNet channel standard deviation (R, G, B) of images scaled to [0, 1] (dimensionless). [TV]
IMAGENET_STD: tuple[float, float, float] = (0.229, 0.224, 0.225)

# --- Point-reflector twin -----------------------------------------------------------------------

#: Reflectance gamma of a point reflector per object class (linear, dimensionless). [paper, III-B]
REFLECTANCE_BY_CLASS: MappingProxyType[str, float] = MappingProxyType(
    {"tree": 0.3, "car": 1.0, "pole": 0.6}
)

# --- Class-typical sizes (amodal completion, meshtwin.reconstruct.completion) ------------------

#: Class-typical body (length, width, height) [m] of each vehicle class: the box an amodally
#: completed vehicle gets (never smaller than what is visible of it). Car: a compact/mid-size
#: passenger car [OEM]. Van: a large panel van [OEM]. Bus: a 12 m single-deck city bus at the
#: 2.55 m width limit [EU, OEM]. Truck: a rigid box truck, 8-10 m long, 2.5 m wide, 3.5-4.0 m high
#: (below the 4.0 m limit) [EU]. Rounded values of a class, not of any one model.
VEHICLE_SIZE_M: MappingProxyType[str, tuple[float, float, float]] = MappingProxyType(
    {
        "car": (4.5, 1.8, 1.5),
        "van": (5.5, 2.0, 2.4),
        "bus": (12.0, 2.55, 3.2),
        "truck": (9.0, 2.5, 3.8),
    }
)

#: Radius of a completed tree's trunk [m] (stated reasoning: urban street trees have trunk
#: diameters of about 0.2-0.6 m at breast height; 0.4 m is the middle of that range).
TREE_TRUNK_RADIUS_M: float = 0.2

#: Least depth of a completed building behind its facade [m] (stated reasoning: a street-front
#: building is at least one row of rooms, about 10 m, deep; the radio paths of the street only
#: meet its facade and side walls, so a deeper true building changes nothing in front of it).
BUILDING_MIN_DEPTH_M: float = 10.0

# --- Associating instances across frames (meshtwin.sitetwin.associate) ------------------------
# A segmenter numbers the instances of every image anew, so the site twin pairs each frame's
# instances with the objects ("tracks") of the earlier frames from what perception gives: masks
# (the BS camera is fixed, so a static object covers the same pixels in every frame) and range.
# Both values below are set from the reasoning given with them, not fitted. Checked on
# development data generated for the purpose (``meshtwin synth scenes/synth32.json --samples 30
# --seed 1032 --width 480 --height 270``: a seen scenario at another seed, no benchmark sample),
# 30 frames of ``noisy`` perception: at ``mild`` and ``harsh`` every static object of >= 50 px
# (buildings, trees, poles, signs) fell in one track over all its frames and no track held two
# objects (counted over the frames in which a perceived instance overlapped the object by an IoU
# of at least 0.5); a range ratio of 1.2 instead split each ``harsh`` object into 2-3 tracks.

#: Least occlusion-aware mask IoU (dimensionless) of a frame's instance and a track for them to
#: be one object: the PASCAL VOC / COCO criterion for two masks of one object (IoU >= 0.5). A
#: static object seen by a fixed camera repeats its mask up to segmentation noise (a bleed or
#: erosion of 1-2 px moves the border of a mask tens of pixels across by a few per cent of its
#: width), and the pixels of the track that a nearer object hides in the frame do not count
#: against it (the occlusion by passing vehicles is why the IoU is occlusion-aware), so the same
#: object stays above 0.5; two different objects, which share at most a border, stay below it.
#: Above 0.5 a mask can also match at most one of two disjoint masks.
ASSOCIATION_MIN_IOU: float = 0.5

#: Largest ratio (dimensionless, >= 1) between a frame's range and a track's range on the pixels
#: they share for them to be one object (the median over those pixels), and the factor by which
#: a frame's range at a pixel must lie nearer than the track's remembered range to count as an
#: occluder in front of it (or farther than the nearest track remembered there, as an occluder
#: that has left). Stated reasoning: the ``noisy`` backend's harshest global depth-scale error
#: (std 0.10 of the log-scale per frame, ``harsh``) gives a frame-to-frame log-ratio std of 0.14,
#: and log(1.5) = 0.41 is 2.9 of those stds; an occluder in a street (a vehicle or person in
#: front of a facade, a tree or a pole) stands at well under 2/3 of the range of what it hides,
#: so it is told apart.
ASSOCIATION_MAX_RANGE_RATIO: float = 1.5

# --- Metrics ------------------------------------------------------------------------------------

#: Number of ranked predictions the DBA score averages over (Y_1..Y_3). [DS6G]
DBA_MAX_K: int = 3

#: Beam-distance normalisation Delta of the DBA score [beams]. [DS6G]
DBA_DELTA: int = 5

#: Random phase draws per sample of the hedged ranking (:mod:`meshtwin.beams.decision`): the
#: chance that a beam is the best is estimated to about +-3 points (binomial, p = 0.5).
PHASE_DRAWS: int = 256

# --- Geodesy ------------------------------------------------------------------------------------

#: WGS-84 semi-major axis [m]. [NIMA]
WGS84_A_M: float = 6_378_137.0

#: WGS-84 flattening (dimensionless). [NIMA]
WGS84_F: float = 1.0 / 298.257223563

#: WGS-84 first eccentricity squared (dimensionless), e^2 = f (2 - f).
WGS84_E2: float = WGS84_F * (2.0 - WGS84_F)

#: WGS-84 semi-minor axis [m], b = a (1 - f).
WGS84_B_M: float = WGS84_A_M * (1.0 - WGS84_F)

__all__ = [name for name in dir() if name.isupper()]
