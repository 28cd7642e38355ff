"""Codebooks of the BS array and their power patterns on the 180-bin azimuth grid.

* **L2** (narrow): 64 beams of the full 16-element ULA, w_k = a(theta_k) / sqrt(N), steering
  directions theta_k equally spaced over -50..+50 deg by default (or equally spaced in sin(theta),
  a DFT-like grid). Beam 0 points furthest to the right of the image (most negative azimuth).
* **L1** (wide): 6 beams formed physically by exciting only a centred sub-array of M = 4 elements
  (the others get weight 0), steered to the centres of 6 equal sectors of the same span:
  w = a_M(phi_i) / sqrt(M). A 4-element array has a 26 deg half-power beamwidth at broadside, so
  the array factors of neighbouring L1 beams (16.7 deg apart) cross 1.2 dB below their peaks, at
  the cost of 6 dB less peak gain than an L2 beam. The sub-array size is configurable.
  With the element pattern multiplied in, the outer L1 beams peak further inside the span than
  their steering directions (at -33 and +33 deg instead of -41.7 and +41.7 deg).

A beam's *pattern* is its receive power gain over the azimuth grid, linear and dimensionless:
b_k(alpha_j) = |w_k^H a(alpha_j)|^2 g_e(alpha_j), the array factor times the element gain (peak N
times the element gain for an L2 beam). Patterns can instead be loaded from measurements
(:func:`load_patterns`), which is what the paper uses.

Each L2 beam is refined from the L1 beam whose pattern is strongest at the L2 beam's steering
direction (:func:`l1_refinement`): after an L1 sweep picks beam i, the L2 sweep covers
``refinement[i]``.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin._io import atomic_write
from meshtwin.beams.array import angle_grid_deg, element_gain, steering_vector
from meshtwin.constants import (
    CODEBOOK_SPAN_DEG,
    ELEMENT_SPACING_WAVELENGTHS,
    L1_SUBARRAY_ELEMENTS,
    NUM_ANGLE_BINS,
    NUM_ANTENNAS,
    NUM_L1_BEAMS,
    NUM_L2_BEAMS,
)

__all__ = [
    "Codebook",
    "array_factor",
    "array_patterns",
    "l1_codebook",
    "l1_refinement",
    "l2_codebook",
    "load_patterns",
    "pattern_at",
    "save_patterns",
    "steered_weights",
]


@dataclasses.dataclass(frozen=True)
class Codebook:
    """A set of beams and their power patterns.

    Attributes
    ----------
    name : str
        ``"L1"``, ``"L2"`` or a user label.
    steering_deg : ndarray, shape (num_beams,)
        Steering (peak) azimuth of each beam [deg], counter-clockwise from the boresight.
    patterns : ndarray, shape (num_beams, 180)
        Power gain of each beam on the grid alpha_j = -90 + j deg (linear, >= 0).
    weights : ndarray, shape (num_beams, num_antennas), complex, or None
        Combining weights w_k (received signal w_k^H h); ``None`` for measured patterns.

    Examples
    --------
    >>> import numpy as np
    >>> flat = Codebook("flat", steering_deg=[0.0], patterns=np.ones((1, 180)))
    >>> flat.num_beams, flat.patterns.shape, flat.weights is None
    (1, (1, 180), True)
    """

    name: str
    steering_deg: NDArray
    patterns: NDArray
    weights: NDArray | None = None

    def __post_init__(self) -> None:
        steer = np.asarray(self.steering_deg, dtype=np.float64)
        pat = np.asarray(self.patterns, dtype=np.float64)
        if steer.ndim != 1 or steer.size == 0:
            raise ValueError(
                f"Codebook.steering_deg: expected shape (num_beams,), got {steer.shape}"
            )
        if pat.shape != (steer.size, NUM_ANGLE_BINS):
            raise ValueError(
                f"Codebook.patterns: expected shape ({steer.size}, {NUM_ANGLE_BINS}), "
                f"got {pat.shape}"
            )
        if not np.all(np.isfinite(pat)) or np.any(pat < 0):
            raise ValueError(
                "Codebook.patterns must be finite and non-negative (linear power gain)"
            )
        object.__setattr__(self, "steering_deg", steer)
        object.__setattr__(self, "patterns", pat)
        if self.weights is not None:
            w = np.asarray(self.weights, dtype=np.complex128)
            if w.ndim != 2 or w.shape[0] != steer.size:
                raise ValueError(
                    f"Codebook.weights: expected shape ({steer.size}, num_antennas), got {w.shape}"
                )
            object.__setattr__(self, "weights", w)

    @property
    def num_beams(self) -> int:
        """Number of beams."""
        return int(self.steering_deg.size)

    def beam_powers(self, channel: ArrayLike) -> NDArray:
        """Received power of every beam, |w_k^H h|^2, for per-element channels.

        Parameters
        ----------
        channel : array_like, shape (..., num_antennas), complex
            Narrowband per-element channel h.

        Returns
        -------
        ndarray, shape (..., num_beams)

        Examples
        --------
        A plane wave along an L2 beam's steering direction is received best by that beam, with
        the array gain N = 16:

        >>> from meshtwin.beams import steering_vector
        >>> l2 = l2_codebook()
        >>> y = l2.beam_powers(steering_vector(l2.steering_deg[5]))
        >>> y.shape, int(y.argmax()), round(float(y.max()), 3)
        ((64,), 5, 16.0)
        """
        if self.weights is None:
            raise ValueError(
                f"codebook {self.name!r} has measured patterns and no weights; beam powers from a "
                "channel need weights"
            )
        h = np.asarray(channel)
        if h.shape[-1] != self.weights.shape[1]:
            raise ValueError(
                f"channel: expected last dimension {self.weights.shape[1]} (antennas), "
                f"got shape {h.shape}"
            )
        return np.abs(h @ self.weights.conj().T) ** 2


def _check_span(span_deg: tuple[float, float]) -> tuple[float, float]:
    lo, hi = (float(s) for s in span_deg)
    if not (np.isfinite(lo) and np.isfinite(hi) and -90.0 < lo < hi < 90.0):
        raise ValueError(f"span_deg must satisfy -90 < min < max < 90 degrees, got {span_deg}")
    return lo, hi


def array_patterns(
    weights: ArrayLike,
    spacing_wavelengths: float = ELEMENT_SPACING_WAVELENGTHS,
    element_pattern: str = "tr38901",
) -> NDArray:
    """Power patterns |w^H a(alpha_j)|^2 g_e(alpha_j) of weight vectors on the 180-bin grid.

    Parameters
    ----------
    weights : array_like, shape (num_beams, num_antennas), complex
    spacing_wavelengths : float
        Element spacing [wavelengths].
    element_pattern : {"tr38901", "iso"}
        See :func:`meshtwin.beams.array.element_gain`.

    Returns
    -------
    ndarray, shape (num_beams, 180)

    Examples
    --------
    The broadside beam of the 16-element array peaks at 0 deg with gain N = 16:

    >>> from meshtwin.beams import angle_grid_deg, steering_vector
    >>> w = steering_vector([0.0]) / 4.0
    >>> b = array_patterns(w, element_pattern="iso")
    >>> b.shape, round(float(b.max()), 3), float(angle_grid_deg()[b.argmax()])
    ((1, 180), 16.0, 0.0)
    """
    grid = angle_grid_deg()
    factor = array_factor(weights, grid, spacing_wavelengths)
    return factor * element_gain(grid, element_pattern)[None, :]


def array_factor(
    weights: ArrayLike,
    azimuth_deg: ArrayLike,
    spacing_wavelengths: float = ELEMENT_SPACING_WAVELENGTHS,
) -> NDArray:
    """Array power gains |w^H a(alpha)|^2 of weight vectors towards azimuths (no element gain;
    for a wave from below the array, pass its cone azimuth).

    Parameters
    ----------
    weights : array_like, shape (num_beams, num_antennas), complex
    azimuth_deg : array_like, shape (n,)
        [deg].
    spacing_wavelengths : float

    Returns
    -------
    ndarray, shape (num_beams, n)
        Linear, dimensionless.
    """
    w = np.atleast_2d(np.asarray(weights, dtype=np.complex128))
    a = steering_vector(np.asarray(azimuth_deg, dtype=np.float64), w.shape[1], spacing_wavelengths)
    return np.abs(w.conj() @ a.T) ** 2


def l2_codebook(
    num_beams: int = NUM_L2_BEAMS,
    span_deg: tuple[float, float] = CODEBOOK_SPAN_DEG,
    num_antennas: int = NUM_ANTENNAS,
    spacing_wavelengths: float = ELEMENT_SPACING_WAVELENGTHS,
    spacing: str = "angle",
    element_pattern: str = "tr38901",
) -> Codebook:
    """The narrow-beam codebook of the full array.

    Parameters
    ----------
    num_beams : int
        Number of beams (64 in DeepSense 6G).
    span_deg : (float, float)
        Steering directions of the first and last beam [deg].
    num_antennas : int
        Array size N.
    spacing_wavelengths : float
        Element spacing [wavelengths].
    spacing : {"angle", "sine"}
        Steering directions equally spaced in angle, or in sin(angle) (DFT-like).
    element_pattern : {"tr38901", "iso"}
        Element pattern multiplied into the patterns.

    Examples
    --------
    64 beams over -50..+50 deg, beam 0 the most negative azimuth:

    >>> import numpy as np
    >>> l2 = l2_codebook()
    >>> l2.num_beams, l2.patterns.shape, l2.weights.shape
    (64, (64, 180), (64, 16))
    >>> l2.steering_deg[[0, -1]].tolist()
    [-50.0, 50.0]
    >>> np.round(l2_codebook(5, span_deg=(-30.0, 30.0), spacing="sine").steering_deg, 3).tolist()
    [-30.0, -14.478, 0.0, 14.478, 30.0]

    Without the element pattern every beam peaks at the array gain N:

    >>> iso = l2_codebook(3, span_deg=(-10.0, 10.0), element_pattern="iso")
    >>> np.round(iso.patterns.max(axis=1), 3).tolist()
    [16.0, 16.0, 16.0]
    """
    if int(num_beams) < 1:
        raise ValueError(f"num_beams must be >= 1, got {num_beams}")
    lo, hi = _check_span(span_deg)
    if spacing == "angle":
        steer = np.linspace(lo, hi, int(num_beams))
    elif spacing == "sine":
        steer = np.degrees(
            np.arcsin(np.linspace(np.sin(np.radians(lo)), np.sin(np.radians(hi)), int(num_beams)))
        )
    else:
        raise ValueError(f"spacing must be 'angle' or 'sine', got {spacing!r}")
    w = steering_vector(steer, num_antennas, spacing_wavelengths) / np.sqrt(num_antennas)
    return Codebook("L2", steer, array_patterns(w, spacing_wavelengths, element_pattern), w)


def l1_codebook(
    num_beams: int = NUM_L1_BEAMS,
    span_deg: tuple[float, float] = CODEBOOK_SPAN_DEG,
    num_antennas: int = NUM_ANTENNAS,
    subarray_elements: int = L1_SUBARRAY_ELEMENTS,
    spacing_wavelengths: float = ELEMENT_SPACING_WAVELENGTHS,
    element_pattern: str = "tr38901",
) -> Codebook:
    """The wide-beam codebook: a centred sub-array steered to the centres of equal sectors.

    Parameters
    ----------
    num_beams : int
        Number of wide beams (6 in the paper).
    span_deg : (float, float)
        Angular span that the sectors partition [deg].
    num_antennas : int
        Size N of the full array (the weights have N entries, zero outside the sub-array).
    subarray_elements : int
        Active elements M, 1 <= M <= N; fewer elements give wider beams.
    spacing_wavelengths : float
        Element spacing [wavelengths].
    element_pattern : {"tr38901", "iso"}

    Examples
    --------
    6 beams of 4 active elements, steered to the centres of six 16.7 deg sectors of -50..+50 deg;
    with the element pattern the outer beams peak further inside:

    >>> import numpy as np
    >>> from meshtwin.beams import angle_grid_deg
    >>> l1 = l1_codebook()
    >>> l1.num_beams, l1.weights.shape, int(np.count_nonzero(l1.weights[0]))
    (6, (6, 16), 4)
    >>> np.round(l1.steering_deg, 3).tolist()
    [-41.667, -25.0, -8.333, 8.333, 25.0, 41.667]
    >>> angle_grid_deg()[l1.patterns.argmax(axis=1)].tolist()
    [-33.0, -21.0, -7.0, 7.0, 21.0, 33.0]
    """
    if int(num_beams) < 1:
        raise ValueError(f"num_beams must be >= 1, got {num_beams}")
    m = int(subarray_elements)
    if not 1 <= m <= int(num_antennas):
        raise ValueError(
            f"subarray_elements must lie in [1, num_antennas={num_antennas}], "
            f"got {subarray_elements}"
        )
    lo, hi = _check_span(span_deg)
    width = (hi - lo) / num_beams
    steer = lo + width * (np.arange(num_beams) + 0.5)
    first = (int(num_antennas) - m) // 2
    w = np.zeros((int(num_beams), int(num_antennas)), dtype=np.complex128)
    w[:, first : first + m] = steering_vector(steer, m, spacing_wavelengths) / np.sqrt(m)
    return Codebook("L1", steer, array_patterns(w, spacing_wavelengths, element_pattern), w)


def steered_weights(
    weights: ArrayLike,
    steering_deg: ArrayLike,
    offsets_deg: ArrayLike,
    gains_db: ArrayLike,
    num_antennas: int = NUM_ANTENNAS,
    spacing_wavelengths: float = ELEMENT_SPACING_WAVELENGTHS,
) -> NDArray:
    """Beams steered off their model by per-beam offsets and scaled by per-beam gains.

    Beam k's weights are multiplied, element by element, by the phase of
    a(steer_k + offset_k) / a(steer_k), with a the array response (unit modulus): the array
    factor's peak moves by exactly the offset in sine space, its shape stays. Its power is then
    scaled by ``10 ** (gain_k / 10)``. How a hardware codebook differs from its model
    (:func:`meshtwin.synth.deployment.installed_weights`) and how a calibrated site corrects the
    model (site keys ``codebook.l2.steering_offsets_deg``, ``gain_offsets_db``).

    Parameters
    ----------
    weights : array_like, shape (num_beams, num_antennas), complex
        The model beams' weights.
    steering_deg : array_like, shape (num_beams,)
        The model beams' steering angles [deg].
    offsets_deg : array_like, shape (num_beams,)
        Steering offsets [deg] (positive: counter-clockwise, like an azimuth).
    gains_db : array_like, shape (num_beams,)
        Power gains [dB].
    num_antennas : int
    spacing_wavelengths : float

    Returns
    -------
    ndarray, shape (num_beams, num_antennas), complex
    """
    w = np.asarray(weights, dtype=np.complex128)
    steer = np.asarray(steering_deg, dtype=np.float64)
    offsets = np.asarray(offsets_deg, dtype=np.float64)
    gains = np.asarray(gains_db, dtype=np.float64)
    if w.ndim != 2 or not (steer.shape == offsets.shape == gains.shape == (w.shape[0],)):
        raise ValueError(
            f"steered_weights: {offsets.size} offsets and {gains.size} gains for a codebook of "
            f"{w.shape[0] if w.ndim == 2 else '?'} beams ({steer.size} steering angles)"
        )
    a0 = steering_vector(steer, num_antennas, spacing_wavelengths)
    a1 = steering_vector(steer + offsets, num_antennas, spacing_wavelengths)
    ramp = np.exp(1j * (np.angle(a1) - np.angle(a0)))
    return w * ramp * (10.0 ** (gains / 20.0))[:, None]


def pattern_at(codebook: Codebook, azimuth_deg: ArrayLike) -> NDArray:
    """Patterns linearly interpolated at arbitrary azimuths.

    Parameters
    ----------
    codebook : Codebook
    azimuth_deg : array_like, shape (num_samples,)
        Azimuths [deg]; values outside the grid's -90..89 deg take the edge value.

    Returns
    -------
    ndarray, shape (num_samples, num_beams)

    Examples
    --------
    On the grid the patterns themselves, halfway between two bins their mean:

    >>> import numpy as np
    >>> l2 = l2_codebook()
    >>> pattern_at(l2, [0.0, 10.5]).shape
    (2, 64)
    >>> bool(np.allclose(pattern_at(l2, [-90.0, 0.0]), l2.patterns[:, [0, 90]].T))
    True
    >>> bool(np.allclose(pattern_at(l2, [0.5])[0], l2.patterns[:, 90:92].mean(axis=1)))
    True
    """
    az = np.atleast_1d(np.asarray(azimuth_deg, dtype=np.float64))
    if az.ndim != 1:
        raise ValueError(f"azimuth_deg: expected shape (num_samples,), got {az.shape}")
    if not np.all(np.isfinite(az)):
        raise ValueError("azimuth_deg must be finite")
    grid = angle_grid_deg()
    return np.stack([np.interp(az, grid, p) for p in codebook.patterns], axis=1)


def l1_refinement(l1: Codebook, l2: Codebook) -> NDArray:
    """Which L2 beams each L1 beam refines.

    Each L2 beam belongs to exactly one L1 beam: the one with the highest pattern value at the L2
    beam's steering direction.

    Returns
    -------
    ndarray of bool, shape (l1.num_beams, l2.num_beams)
        ``[i, k]`` is True when L2 beam k is swept after L1 beam i was chosen.

    Examples
    --------
    Every L2 beam is refined from exactly one L1 beam:

    >>> refine = l1_refinement(l1_codebook(), l2_codebook())
    >>> refine.shape, refine.sum(axis=1).tolist(), bool((refine.sum(axis=0) == 1).all())
    ((6, 64), [11, 11, 10, 10, 11, 11], True)
    """
    owner = np.argmax(pattern_at(l1, l2.steering_deg), axis=1)
    return owner[None, :] == np.arange(l1.num_beams)[:, None]


# --- Measured patterns --------------------------------------------------------------------------


def _resample(azimuth_deg: NDArray, patterns: NDArray, source: str) -> NDArray:
    if azimuth_deg.ndim != 1 or patterns.ndim != 2 or patterns.shape[1] != azimuth_deg.size:
        raise ValueError(
            f"{source}: expected azimuth_deg of shape (num_angles,) and patterns of shape "
            f"(num_beams, num_angles), got {azimuth_deg.shape} and {patterns.shape}"
        )
    if not (np.all(np.isfinite(azimuth_deg)) and np.all(np.isfinite(patterns))):
        raise ValueError(f"{source}: azimuths and patterns must be finite")
    if np.any(patterns < 0):
        raise ValueError(f"{source}: patterns must be linear power gains (>= 0)")
    order = np.argsort(azimuth_deg)
    az, pat = azimuth_deg[order], patterns[:, order]
    if np.any(np.diff(az) <= 0):
        raise ValueError(f"{source}: azimuth_deg must not repeat")
    grid = angle_grid_deg()
    return np.stack([np.interp(grid, az, p, left=0.0, right=0.0) for p in pat])


def load_patterns(path: str | os.PathLike[str], name: str = "measured") -> Codebook:
    """Load measured beam patterns and resample them onto the 180-bin grid.

    Two formats are read:

    * ``.npz`` with ``azimuth_deg`` (num_angles,) and ``patterns`` (num_beams, num_angles), and
      optionally ``steering_deg`` (num_beams,) and ``weights`` (num_beams, num_antennas);
    * ``.csv`` with a header, the first column the azimuth [deg] and one column per beam.

    Patterns are linear power gains. They are linearly interpolated onto alpha_j = -90 + j deg and
    are 0 outside the measured range. Without ``steering_deg`` a beam's steering direction is the
    azimuth of its measured peak.

    Examples
    --------
    A CSV of two beams measured every 10 deg, resampled to the 1 deg grid:

    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = Path(tmp) / "beams.csv"
    ...     _ = path.write_text("azimuth_deg,beam_0,beam_1\\n-10,1,0\\n0,2,1\\n10,1,4\\n")
    ...     measured = load_patterns(path)
    >>> measured.name, measured.patterns.shape, measured.steering_deg.tolist()
    ('measured', (2, 180), [0.0, 10.0])
    >>> import numpy as np
    >>> np.round(measured.patterns[:, [70, 85, 90, 95, 99]], 3).tolist()
    [[0.0, 1.5, 2.0, 1.5, 1.1], [0.0, 0.5, 1.0, 2.5, 3.7]]
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"beam pattern file {str(p)!r} does not exist")
    steer = weights = None
    if p.suffix == ".npz":
        with np.load(p) as data:
            missing = {"azimuth_deg", "patterns"} - set(data.files)
            if missing:
                raise ValueError(
                    f"{p}: missing arrays {sorted(missing)}; expected 'azimuth_deg' and 'patterns'"
                )
            az = np.asarray(data["azimuth_deg"], dtype=np.float64)
            pat = np.asarray(data["patterns"], dtype=np.float64)
            if "steering_deg" in data.files:
                steer = np.asarray(data["steering_deg"], dtype=np.float64)
            if "weights" in data.files:
                weights = np.asarray(data["weights"])
    elif p.suffix == ".csv":
        try:
            table = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
        except ValueError as err:
            raise ValueError(
                f"{p}: not a numeric CSV of azimuth_deg, beam_0, beam_1, ...: {err}"
            ) from None
        if table.shape[1] < 2:
            raise ValueError(f"{p}: expected at least two columns (azimuth_deg, beam_0, ...)")
        az, pat = table[:, 0], table[:, 1:].T
    else:
        raise ValueError(f"{p}: unknown pattern file type {p.suffix!r}; expected .npz or .csv")
    resampled = _resample(az, pat, str(p))
    if steer is None:
        order = np.argsort(az)
        steer = az[order][np.argmax(pat[:, order], axis=1)]
    return Codebook(name, steer, resampled, weights)


def save_patterns(codebook: Codebook, path: str | os.PathLike[str]) -> Path:
    """Write a codebook's patterns as ``.npz`` (readable by :func:`load_patterns`), atomically.

    Examples
    --------
    >>> import tempfile
    >>> import numpy as np
    >>> from pathlib import Path
    >>> l1 = l1_codebook()
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     back = load_patterns(save_patterns(l1, Path(tmp) / "l1.npz"), name="L1")
    >>> back.num_beams, bool(np.allclose(back.patterns, l1.patterns))
    (6, True)
    >>> bool(np.allclose(back.steering_deg, l1.steering_deg))
    True
    >>> bool(np.allclose(back.weights, l1.weights))
    True
    """
    p = Path(path)
    if p.suffix != ".npz":
        raise ValueError(f"save_patterns(path): expected a .npz file name, got {str(p)!r}")
    arrays = {
        "azimuth_deg": angle_grid_deg(),
        "patterns": codebook.patterns,
        "steering_deg": codebook.steering_deg,
    }
    if codebook.weights is not None:
        arrays["weights"] = codebook.weights
    with atomic_write(p, "wb") as f:
        np.savez(f, **arrays)
    return p
