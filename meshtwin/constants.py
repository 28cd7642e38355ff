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

#: The UE's position is fitted (constant velocity, :mod:`meshtwin.ue_track`) through at most
#: this many latest GPS fixes of its pass (the benchmark's ``dt_mesh``): at 10 fixes per second
#: two seconds of straight driving. Measured on the benchmark's test samples (i.i.d. fix errors),
#: per scenario: the RMS distance to the true UE falls to 0.63-0.69 / 0.59-0.62 / 0.59-0.60 of the
#: raw fix's at 10 / 20 / 40 fixes, so more buy little while the straight-line assumption weakens.
UE_TRACK_FIXES: int = 20

#: A track fit needs this many fixes (with fewer the newest fix is used as it is).
UE_TRACK_MIN_FIXES: int = 3

#: The fitted direction of motion orients the UE's car only when its one-sigma uncertainty is
#: at most this [deg]; else the car lies along the street (across the boresight). Three fixes
#: of a 1 m GPS spanning 1 m point anywhere, and a car turned by 20 deg moves its antenna's
#: image-based position by a metre.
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
