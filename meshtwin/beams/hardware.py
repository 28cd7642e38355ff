"""A 64-beam L2 codebook shaped like the DeepSense 6G testbed's measured built-in codebook.

The published anechoic-chamber measurements (read in ``docs/codebook.md``) show beams that are
narrow at the centre of the span and wide at its ends, peak gains within about 2 dB over the whole
span, and two degenerate edge beams. :func:`deepsense_l2_codebook` builds weights for the
16-element half-wavelength ULA that reproduce those properties:

* **Beams 1..62** (0-based) are steered to equally spaced angles over
  :data:`~meshtwin.constants.DEEPSENSE_STEERING_SPAN_DEG`. Each has a Gaussian amplitude taper
  over the elements whose width is chosen (bisection) so that the beam's half-power beamwidth,
  element pattern included, is ``W(u) = W_c + (W_e - W_c) u^2`` with ``u`` the beam's distance
  from the centre of the span over the half span; its linear phase is chosen (secant steps) so
  that the pattern peaks at the steering angle despite the element pattern's slope. Each beam is
  then scaled so that its peak gain is ``G_c - R u^2`` dB (``R`` the roll-off).
* **Beams 0 and 63** have unit amplitudes and fixed pseudo-random phases (no clean main lobe),
  scaled to peaks :data:`~meshtwin.constants.DEEPSENSE_EDGE_BEAM_PEAKS_DB` below the best beam.

The weights are not unit-norm: scaling a beam to equalise its peak gain also scales the thermal
noise it collects (the generator adds noise per element, before combining), so wide outer beams
have a higher noise floor, as an amplified analogue beam would.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.beams.array import angle_grid_deg, element_gain, steering_vector
from meshtwin.beams.codebook import Codebook, _check_span, array_patterns
from meshtwin.constants import (
    DEEPSENSE_CENTRE_HPBW_DEG,
    DEEPSENSE_EDGE_BEAM_PEAKS_DB,
    DEEPSENSE_EDGE_BEAM_SEED,
    DEEPSENSE_EDGE_HPBW_DEG,
    DEEPSENSE_PEAK_ROLLOFF_DB,
    DEEPSENSE_STEERING_SPAN_DEG,
    ELEMENT_SPACING_WAVELENGTHS,
    NUM_ANTENNAS,
    NUM_L2_BEAMS,
)

__all__ = [
    "DEFAULT_WEIGHTS_FILE",
    "beam_widths_deg",
    "codebook_properties",
    "deepsense_l2_codebook",
    "fit_weights",
    "peak_azimuths_deg",
]

#: Fine azimuth grid [deg] on which beam widths and peaks are measured (0.05 deg steps).
_FINE_GRID_DEG = np.linspace(-90.0, 90.0, 3601)


def _fine_patterns(weights: NDArray, spacing: float, element_pattern: str) -> NDArray:
    """|w^H a(alpha)|^2 g_e(alpha) on the fine grid: (num_beams, 3601)."""
    a = steering_vector(_FINE_GRID_DEG, weights.shape[1], spacing)
    gain = element_gain(_FINE_GRID_DEG, element_pattern)
    return np.abs(np.atleast_2d(weights).conj() @ a.T) ** 2 * gain[None, :]


def _half_power_widths(patterns: NDArray) -> NDArray:
    """Width [deg] of the contiguous region around each row's peak at or above half its peak
    power: (num_beams, 3601) -> (num_beams,)."""
    p = np.atleast_2d(patterns)
    k = np.argmax(p, axis=1)[:, None]
    below = p < 0.5 * np.take_along_axis(p, k, axis=1)
    idx = np.arange(p.shape[1])[None, :]
    lo = np.where(below & (idx < k), idx + 1, 0).max(axis=1)
    hi = np.where(below & (idx > k), idx - 1, p.shape[1] - 1).min(axis=1)
    return _FINE_GRID_DEG[hi] - _FINE_GRID_DEG[lo]


def beam_widths_deg(
    codebook: Codebook,
    spacing_wavelengths: float = ELEMENT_SPACING_WAVELENGTHS,
    element_pattern: str = "tr38901",
) -> NDArray:
    """Half-power beamwidth [deg] of each beam of a codebook with weights: (num_beams,).

    Measured on a 0.05 deg grid around each pattern's global peak.
    """
    if codebook.weights is None:
        fine = np.stack([np.interp(_FINE_GRID_DEG, angle_grid_deg(), p) for p in codebook.patterns])
    else:
        fine = _fine_patterns(codebook.weights, spacing_wavelengths, element_pattern)
    return _half_power_widths(fine)


def peak_azimuths_deg(
    codebook: Codebook,
    spacing_wavelengths: float = ELEMENT_SPACING_WAVELENGTHS,
    element_pattern: str = "tr38901",
) -> NDArray:
    """Azimuth [deg] of each beam's pattern peak: (num_beams,)."""
    if codebook.weights is None:
        return angle_grid_deg()[np.argmax(codebook.patterns, axis=1)]
    fine = _fine_patterns(codebook.weights, spacing_wavelengths, element_pattern)
    return _FINE_GRID_DEG[np.argmax(fine, axis=1)]


def _tapers(sigma: NDArray, n: int) -> NDArray:
    """Unit-norm Gaussian amplitude tapers of ``sigma`` elements over ``n`` elements:
    (num_beams,) -> (num_beams, n)."""
    x = np.arange(n) - (n - 1) / 2.0
    t = np.exp(-0.5 * (x[None, :] / np.asarray(sigma, dtype=np.float64)[:, None]) ** 2)
    return t / np.sqrt(np.sum(t * t, axis=1, keepdims=True))


#: Taper sigma bracket [elements] of the beam-width search: small = wide beam, large = uniform.
_SIGMA_BRACKET = (0.3, 1e3)
#: Bisection stops when the bracket's ratio falls below this (0.2 % in sigma), or after
#: ``_MAX_BISECTIONS`` halvings.
_SIGMA_RATIO_TOL = 1.002
_MAX_BISECTIONS = 60
#: Phase steps stop when the peak lies within this of the target [deg] (the fine grid's step),
#: or after ``_MAX_PHASE_STEPS`` steps.
_PEAK_TOL_DEG = 0.05
_MAX_PHASE_STEPS = 10


def _beams_for_widths(
    target_deg: NDArray, width_deg: NDArray, n: int, spacing: float, element_pattern: str
) -> NDArray:
    """Weights (num_beams, n) peaking at ``target_deg`` (num_beams,) [deg] (element pattern
    included) whose half-power widths are ``width_deg`` (num_beams,) [deg].

    For all beams at once: bisection on a Gaussian taper's sigma (the uniform array when even it
    is wider than asked), then fixed-point steps on the linear phase that move each peak onto
    its target. Each beam stops on its own criterion, as a beam-by-beam search would.
    """
    target = np.asarray(target_deg, dtype=np.float64)
    want = np.asarray(width_deg, dtype=np.float64)
    a_fine = steering_vector(_FINE_GRID_DEG, n, spacing)  # (3601, n)
    gain = element_gain(_FINE_GRID_DEG, element_pattern)

    def fine(w: NDArray) -> NDArray:
        return np.abs(w.conj() @ a_fine.T) ** 2 * gain[None, :]

    steer0 = steering_vector(target, n, spacing)  # (B, n)
    lo = np.full(target.shape, _SIGMA_BRACKET[0])
    hi = np.full(target.shape, _SIGMA_BRACKET[1])
    active = _half_power_widths(fine(_tapers(hi, n) * steer0)) < want
    for _ in range(_MAX_BISECTIONS):
        if not active.any():
            break
        mid = np.sqrt(lo[active] * hi[active])
        wider = _half_power_widths(fine(_tapers(mid, n) * steer0[active])) > want[active]
        lo[active] = np.where(wider, mid, lo[active])
        hi[active] = np.where(wider, hi[active], mid)
        active &= ~(hi / lo < _SIGMA_RATIO_TOL)
    taper = _tapers(hi, n)
    steer = target.copy()
    w = np.empty((target.size, n), dtype=np.complex128)
    active = np.ones(target.shape, dtype=bool)
    for _ in range(_MAX_PHASE_STEPS):
        w[active] = taper[active] * steering_vector(steer[active], n, spacing)
        peak = _FINE_GRID_DEG[np.argmax(fine(w[active]), axis=1)]
        done = np.abs(peak - target[active]) < _PEAK_TOL_DEG
        idx = np.flatnonzero(active)
        steer[idx[~done]] = np.clip(
            steer[idx[~done]] + (target[idx[~done]] - peak[~done]), -89.0, 89.0
        )
        active[idx[done]] = False
        if not active.any():
            break
    return w


def deepsense_l2_codebook(
    num_beams: int = NUM_L2_BEAMS,
    span_deg: tuple[float, float] = DEEPSENSE_STEERING_SPAN_DEG,
    centre_hpbw_deg: float = DEEPSENSE_CENTRE_HPBW_DEG,
    edge_hpbw_deg: float = DEEPSENSE_EDGE_HPBW_DEG,
    peak_rolloff_db: float = DEEPSENSE_PEAK_ROLLOFF_DB,
    edge_beam_peaks_db: tuple[float, float] = DEEPSENSE_EDGE_BEAM_PEAKS_DB,
    num_antennas: int = NUM_ANTENNAS,
    spacing_wavelengths: float = ELEMENT_SPACING_WAVELENGTHS,
    element_pattern: str = "tr38901",
) -> Codebook:
    """The DeepSense-like narrow-beam codebook (module docstring).

    Parameters
    ----------
    num_beams : int
        Beams, including the two degenerate edge beams (64; at least 4).
    span_deg : (float, float)
        Steering angles of the first and last regular beam (0-based 1 and ``num_beams - 2``)
        [deg].
    centre_hpbw_deg, edge_hpbw_deg : float
        Half-power beamwidth at the centre and at the ends of the span [deg].
    peak_rolloff_db : float
        Peak-gain drop from the centre of the span to its ends [dB], >= 0.
    edge_beam_peaks_db : (float, float)
        Peak gain of beam 0 and of the last beam relative to the best beam [dB], <= 0.
    num_antennas : int
    spacing_wavelengths : float
        Element spacing [wavelengths].
    element_pattern : {"tr38901", "iso"}

    Built once per set of arguments (cached; the Codebook is immutable).

    Returns
    -------
    Codebook
        Name ``"L2"``; ``steering_deg`` (num_beams,) holds the regular beams' steering angles
        and, for the two degenerate beams, the span extended by one step; ``patterns``
        (num_beams, 180); ``weights`` (num_beams, num_antennas) complex.

    Examples
    --------
    >>> cb = deepsense_l2_codebook()
    >>> cb.patterns.shape, float(cb.steering_deg[1]), float(cb.steering_deg[62])
    ((64, 180), -49.0, 35.0)
    """
    return _build(
        int(num_beams),
        tuple(float(v) for v in span_deg),
        float(centre_hpbw_deg),
        float(edge_hpbw_deg),
        float(peak_rolloff_db),
        tuple(float(v) for v in edge_beam_peaks_db),
        int(num_antennas),
        float(spacing_wavelengths),
        str(element_pattern),
    )


#: The weights that the search gives for the default arguments (shipped, since the search takes
#: about 0.1 s of CPU in every process): a ``.npz`` with ``weights`` (64, 16) complex128 and
#: ``arguments``, the repr of the argument tuple they belong to. Rebuilt by
#: :func:`write_default_weights`; ``tests/beams/test_hardware.py`` checks that the search
#: reproduces them.
DEFAULT_WEIGHTS_FILE = Path(__file__).with_name("deepsense_l2_default.npz")


def _default_arguments() -> tuple:
    return (
        NUM_L2_BEAMS,
        tuple(float(v) for v in DEEPSENSE_STEERING_SPAN_DEG),
        float(DEEPSENSE_CENTRE_HPBW_DEG),
        float(DEEPSENSE_EDGE_HPBW_DEG),
        float(DEEPSENSE_PEAK_ROLLOFF_DB),
        tuple(float(v) for v in DEEPSENSE_EDGE_BEAM_PEAKS_DB),
        NUM_ANTENNAS,
        float(ELEMENT_SPACING_WAVELENGTHS),
        "tr38901",
        DEEPSENSE_EDGE_BEAM_SEED,
    )


def _shipped_weights(arguments: tuple) -> NDArray | None:
    """The shipped weights when ``arguments`` are the defaults they were searched for."""
    if arguments != _default_arguments() or not DEFAULT_WEIGHTS_FILE.is_file():
        return None
    with np.load(DEFAULT_WEIGHTS_FILE) as data:
        if str(data["arguments"]) != repr(arguments):
            return None
        return np.array(data["weights"], dtype=np.complex128)


def write_default_weights(path: str | Path = DEFAULT_WEIGHTS_FILE) -> Path:
    """Run the search for the default arguments and write its weights to ``path`` (``.npz``).

    Run it after changing a ``DEEPSENSE_*`` constant: ``python -c "from meshtwin.beams.hardware
    import write_default_weights; write_default_weights()"``.
    """
    from meshtwin._io import atomic_write

    arguments = _default_arguments()
    weights = _search(*arguments[:-1])
    path = Path(path)
    with atomic_write(path, "wb") as fh:
        np.savez(fh, weights=weights, arguments=np.array(repr(arguments)))
    return path


@functools.lru_cache(maxsize=8)
def _build(
    nb,
    span_deg,
    centre_hpbw_deg,
    edge_hpbw_deg,
    peak_rolloff_db,
    edge_beam_peaks_db,
    num_antennas,
    spacing_wavelengths,
    element_pattern,
) -> Codebook:
    if nb < 4:
        raise ValueError(f"num_beams must be at least 4 (two edge beams and two regular), got {nb}")
    lo, hi = _check_span(span_deg)
    if not 0 < centre_hpbw_deg <= edge_hpbw_deg < 180:
        raise ValueError(
            "beamwidths must satisfy 0 < centre_hpbw_deg <= edge_hpbw_deg < 180, got "
            f"{centre_hpbw_deg}, {edge_hpbw_deg}"
        )
    if not peak_rolloff_db >= 0 or any(not p <= 0 for p in edge_beam_peaks_db):
        raise ValueError(
            "peak_rolloff_db must be >= 0 and edge_beam_peaks_db <= 0, got "
            f"{peak_rolloff_db}, {edge_beam_peaks_db}"
        )
    n, d = int(num_antennas), float(spacing_wavelengths)
    arguments = (
        nb,
        span_deg,
        centre_hpbw_deg,
        edge_hpbw_deg,
        peak_rolloff_db,
        edge_beam_peaks_db,
        n,
        d,
        element_pattern,
        DEEPSENSE_EDGE_BEAM_SEED,
    )
    w = _shipped_weights(arguments)
    if w is None:
        w = _search(*arguments[:-1])
    step = (hi - lo) / max(nb - 3, 1)
    steering = np.concatenate([[lo - step], np.linspace(lo, hi, nb - 2), [hi + step]])
    return Codebook("L2", steering, array_patterns(w, d, element_pattern), w)


def _search(
    nb: int,
    span_deg: tuple[float, float],
    centre_hpbw_deg: float,
    edge_hpbw_deg: float,
    peak_rolloff_db: float,
    edge_beam_peaks_db: tuple[float, float],
    n: int,
    d: float,
    element_pattern: str,
) -> NDArray:
    """The beam-width search of the module docstring: weights (nb, n) complex."""
    lo, hi = span_deg
    steer = np.linspace(lo, hi, nb - 2)
    centre, half = (lo + hi) / 2.0, (hi - lo) / 2.0
    u = np.abs(steer - centre) / half
    widths = centre_hpbw_deg + (edge_hpbw_deg - centre_hpbw_deg) * u**2
    regular = _beams_for_widths(steer, widths, n, d, element_pattern)
    peaks = _fine_patterns(regular, d, element_pattern).max(axis=1)
    k_centre = int(np.argmin(u))
    best = peaks[k_centre]
    want = best * 10.0 ** (-peak_rolloff_db * u**2 / 10.0)
    regular = regular * np.sqrt(want / peaks)[:, None]
    rng = np.random.default_rng(DEEPSENSE_EDGE_BEAM_SEED)
    edges = np.exp(2j * np.pi * rng.random((2, n))) / np.sqrt(n)
    edge_peaks = _fine_patterns(edges, d, element_pattern).max(axis=1)
    target = best * 10.0 ** (np.asarray(edge_beam_peaks_db, dtype=float) / 10.0)
    edges = edges * np.sqrt(target / edge_peaks)[:, None]
    return np.concatenate([edges[:1], regular, edges[1:]])


def codebook_properties(
    codebook: Codebook,
    spacing_wavelengths: float = ELEMENT_SPACING_WAVELENGTHS,
    element_pattern: str = "tr38901",
) -> dict:
    """The properties the realism table reports, measured from a codebook's patterns.

    Returns
    -------
    dict
        ``peak_azimuth_deg`` (first, last) of the beams after dropping any degenerate edge beam
        (peak more than 6 dB below the best); ``peak_gain_spread_db`` over those beams;
        ``edge_beam_peaks_db`` of beams 0 and -1 relative to the best [dB]; ``hpbw_deg``
        {"min", "centre", "max"} over the regular beams.
    """
    fine_peak = peak_azimuths_deg(codebook, spacing_wavelengths, element_pattern)
    if codebook.weights is None:
        gains = codebook.patterns.max(axis=1)
    else:
        gains = _fine_patterns(codebook.weights, spacing_wavelengths, element_pattern).max(axis=1)
    rel_db = 10.0 * np.log10(gains / gains.max())
    regular = np.arange(codebook.num_beams)
    for end in (0, -1):
        if rel_db[end] < -6.0:
            regular = regular[regular != regular[end]]
    widths = beam_widths_deg(codebook, spacing_wavelengths, element_pattern)[regular]
    mid = regular[np.argmin(np.abs(fine_peak[regular] - np.median(fine_peak[regular])))]
    return {
        "peak_azimuth_deg": [float(fine_peak[regular[0]]), float(fine_peak[regular[-1]])],
        "peak_gain_spread_db": float(rel_db[regular].max() - rel_db[regular].min()),
        "edge_beam_peaks_db": [float(rel_db[0]), float(rel_db[-1])],
        "hpbw_deg": {
            "min": float(widths.min()),
            "centre": float(beam_widths_deg(codebook, spacing_wavelengths, element_pattern)[mid]),
            "max": float(widths.max()),
        },
    }


def fit_weights(
    patterns: ArrayLike,
    num_antennas: int = NUM_ANTENNAS,
    spacing_wavelengths: float = ELEMENT_SPACING_WAVELENGTHS,
    element_pattern: str = "tr38901",
) -> tuple[NDArray, NDArray]:
    """Combining weights whose patterns match given (e.g. measured) power patterns.

    For each beam, least squares over the complex weights w (``num_antennas`` unknowns) of
    ``|w^H a(alpha_j)|^2 g_e(alpha_j) - b(alpha_j)`` on the 180-bin grid, started from a uniform
    beam steered at the pattern's peak and scaled to its peak gain. The fit is non-convex; a
    pattern that no array of this size can form (or a noisy measurement) keeps a residual.

    Parameters
    ----------
    patterns : array_like, shape (num_beams, 180)
        Linear power patterns on the grid alpha_j = -90 + j deg.
    num_antennas : int
    spacing_wavelengths : float
    element_pattern : {"tr38901", "iso"}
        The element pattern the weights' patterns include (that of the traced array).

    Returns
    -------
    weights : ndarray, shape (num_beams, num_antennas), complex
    relative_error : ndarray, shape (num_beams,)
        ``||fit - b|| / ||b||`` per beam (0 for an exact fit).
    """
    from scipy.optimize import least_squares

    b = np.asarray(patterns, dtype=np.float64)
    if b.ndim != 2 or b.shape[1] != angle_grid_deg().size or not np.all(np.isfinite(b)):
        raise ValueError(
            f"patterns: expected finite values of shape (num_beams, {angle_grid_deg().size}), "
            f"got shape {b.shape}"
        )
    n = int(num_antennas)
    grid = angle_grid_deg()
    a = steering_vector(grid, n, spacing_wavelengths)  # (180, n)
    g = element_gain(grid, element_pattern)
    out = np.zeros((b.shape[0], n), dtype=np.complex128)
    err = np.zeros(b.shape[0])
    for k, target in enumerate(b):
        scale = float(target.max())
        if scale <= 0:
            err[k] = 0.0
            continue
        t = target / scale

        def residual(x, t=t):
            y = a @ (x[:n] - 1j * x[n:])  # w^H a(alpha_j) for w = x_re + j x_im
            return np.abs(y) ** 2 * g - t

        def jacobian(x):
            c = np.conj(a @ (x[:n] - 1j * x[n:]))[:, None] * a  # conj(y_j) a_jn
            return 2.0 * g[:, None] * np.concatenate([c.real, c.imag], axis=1)

        w0 = steering_vector(grid[np.argmax(t)], n, spacing_wavelengths)
        w0 = w0 / np.sqrt(np.max(np.abs(a @ w0.conj()) ** 2 * g))
        x0 = np.concatenate([w0.real, w0.imag])
        fit = least_squares(residual, x0, jac=jacobian, method="lm")
        w = (fit.x[:n] + 1j * fit.x[n:]) * np.sqrt(scale)
        out[k] = w
        err[k] = float(np.linalg.norm(fit.fun) / np.linalg.norm(t))
    return out, err
