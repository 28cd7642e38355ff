"""The paper's adaptation: a linear map M (180 x 180) from twin profiles to measured profiles.

M minimises the mean squared error between M r_DT and the measured profile r_meas (Eq. 1 of the
measured beam powers) over a calibration set. Two solvers:

* ``"sgd"`` — as the paper: mini-batch stochastic gradient descent, batch 256, learning rate
  1e-3, starting from the identity (momentum 0.9 and the number of epochs are ours, documented
  defaults). With ``validation_share > 0`` (default 0.2) that share of the calibration samples is
  held out and the map of the epoch with the lowest held-out loss is kept (early stopping):
  M has 32,400 parameters and a calibration set has about 100 samples, so running SGD to
  convergence overfits (in the demo benchmark, M fitted on 32 samples to convergence lowered
  the DBA of every twin it adapted).
* ``"ridge"`` — closed form, M = R_meas^T R_DT (R_DT^T R_DT + lambda I)^-1, the minimiser of the
  same loss plus lambda ||M - 0||^2 scaled per sample.

Why the paper's map can lower the DBA (measured on the demo benchmark): its target, the measured
profile of Eq. 1, is itself a poor beam predictor once passed through Eq. 2 (DBA 0.68 on the
demo's 133 test samples, against 0.78 for the mesh twin's own profile). Eq. 1 followed by Eq. 2
smooths the measured powers with the codebook's Gram matrix b_k^T b_j, and with an element
pattern the Gram row of each of the outer nine beams on either side peaks at its inner
neighbour: over all 320 demo samples, even a one-beam profile (K = 1) comes back as the
measured best beam only 56 % of the time. A map fitted to reproduce r_meas learns that smoothing.

:func:`fit_beam_linear` (ours, beyond the paper) therefore fits M in the domain the tasks score:
the Eq. 2 beam powers of the adapted profile against the measured beam powers, in closed form,
with a ridge pull toward the (scaled) identity whose weight is chosen by k-fold cross-validation
on the calibration set. With little data the validation picks a strong pull and M stays near the
identity instead of overfitting.

Profiles are normalised to unit peak before fitting and applying (twin and measurement live on
different power scales: path gains vs. measured mW; the tasks only use their shape). The map is
saved with the configuration it was fitted for (codebook, receiver response, simulator mode), and
applying it to profiles from another configuration raises an error.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin._io import atomic_write, read_json, read_npz
from meshtwin.beams.profile import unit_peak
from meshtwin.constants import NUM_ANGLE_BINS

__all__ = [
    "MIN_CALIBRATION_SAMPLES",
    "RIDGE_GRID",
    "CalibrationError",
    "LinearAdaptation",
    "fit_beam_linear",
    "fit_linear",
]

#: Fewer usable calibration samples than this is refused.
MIN_CALIBRATION_SAMPLES = 10

#: Relative ridge weights tried by :func:`fit_beam_linear`'s cross-validation (dimensionless:
#: 1 weighs ||M - I||^2 like the data term of an average sample).
RIDGE_GRID: tuple[float, ...] = tuple(10.0**k for k in range(-3, 5))


class CalibrationError(ValueError):
    """The calibration set cannot support a fit (too small, wrong shape, other codebook)."""


@dataclasses.dataclass(frozen=True)
class LinearAdaptation:
    """A fitted map M and what it was fitted for.

    Attributes
    ----------
    matrix : ndarray, shape (180, 180)
        adapted = normalise(r_DT) @ M.T.
    method : str
        ``"sgd"``, ``"ridge"`` (both fitted to measured profiles) or ``"beam_ridge"`` (fitted to
        measured beam powers, :func:`fit_beam_linear`).
    config : dict
        The twin/codebook configuration (checked by :meth:`apply`).
    loss_curve : ndarray, shape (num_epochs,)
        Training MSE per epoch (SGD) or the single final loss (ridge).
    summary : dict
        Samples used and skipped, final losses.
    """

    matrix: NDArray
    method: str
    config: dict
    loss_curve: NDArray
    summary: dict

    def apply(self, profiles: ArrayLike, config: dict | None = None) -> NDArray:
        """Adapt twin profiles (num_samples, 180) (or (180,)); optionally check the config."""
        if config is not None and config != self.config:
            diff = sorted(
                k for k in set(config) | set(self.config) if config.get(k) != self.config.get(k)
            )
            raise CalibrationError(
                f"this adaptation was fitted for another configuration (differs in {diff})"
            )
        return unit_peak(profiles, fill=0.0) @ self.matrix.T

    def save(self, path: str | Path) -> Path:
        """Write ``<path>.npz`` (matrix, loss curve) and ``<path>.json`` (method, config)."""
        p = Path(path)
        with atomic_write(p.with_suffix(".npz"), "wb") as f:
            np.savez(f, matrix=self.matrix, loss_curve=self.loss_curve)
        with atomic_write(p.with_suffix(".json")) as f:
            json.dump(
                {"method": self.method, "config": self.config, "summary": self.summary}, f, indent=1
            )
        return p.with_suffix(".npz")

    @classmethod
    def load(cls, path: str | Path) -> LinearAdaptation:
        """Read what :meth:`save` wrote."""
        p = Path(path)
        if not p.with_suffix(".npz").is_file() or not p.with_suffix(".json").is_file():
            raise FileNotFoundError(f"{p}: expected {p.with_suffix('.npz')} and .json")
        meta = read_json(p.with_suffix(".json"), "adaptation file")
        z = read_npz(p.with_suffix(".npz"), "adaptation arrays file")
        try:
            return cls(
                z["matrix"], meta["method"], meta["config"], z["loss_curve"], meta["summary"]
            )
        except (KeyError, TypeError) as err:
            raise ValueError(f"{p}: not a saved linear adaptation (missing {err})") from None


def _check(twin_profiles: ArrayLike, measured_profiles: ArrayLike):
    x = np.asarray(twin_profiles, dtype=np.float64)
    y = np.asarray(measured_profiles, dtype=np.float64)
    for name, a in (("twin_profiles", x), ("measured_profiles", y)):
        if a.ndim != 2 or a.shape[1] != NUM_ANGLE_BINS:
            raise CalibrationError(
                f"{name}: expected shape (num_samples, {NUM_ANGLE_BINS}), got {a.shape} "
                "(profiles from another angular grid or codebook?)"
            )
    if x.shape[0] != y.shape[0]:
        raise CalibrationError(f"{x.shape[0]} twin profiles but {y.shape[0]} measured profiles")
    ok = _usable(x, y, "profiles")
    return unit_peak(x[ok], fill=0.0), unit_peak(y[ok], fill=0.0), int((~ok).sum())


def _usable(x: NDArray, y: NDArray, what: str) -> NDArray:
    """Rows (num_samples,) bool where both x and y are finite and not all zero; raise when fewer
    than :data:`MIN_CALIBRATION_SAMPLES` remain (``what`` names the skipped kind in the error)."""
    ok = np.all(np.isfinite(x), axis=1) & np.all(np.isfinite(y), axis=1)
    ok &= (np.abs(x).max(axis=1) > 0) & (np.abs(y).max(axis=1) > 0)
    if ok.sum() < MIN_CALIBRATION_SAMPLES:
        raise CalibrationError(
            f"only {int(ok.sum())} usable calibration samples (of {x.shape[0]}; samples with NaN "
            f"or all-zero {what} are skipped); at least {MIN_CALIBRATION_SAMPLES} are needed"
        )
    return ok


def fit_linear(
    twin_profiles: ArrayLike,
    measured_profiles: ArrayLike,
    method: str = "sgd",
    config: dict | None = None,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    epochs: int = 3000,
    momentum: float = 0.9,
    ridge: float = 1e-3,
    seed: int = 0,
    validation_share: float = 0.2,
) -> LinearAdaptation:
    """Fit M on a calibration set.

    Parameters
    ----------
    twin_profiles, measured_profiles : array_like, shape (num_samples, 180)
        r_DT and r_meas of the same samples; samples with NaN are skipped (counted).
    method : {"sgd", "ridge"}
    config : dict, optional
        Configuration recorded with M (codebook, mode, ...).
    batch_size, learning_rate, epochs, momentum : SGD settings (paper: 256 and 1e-3).
    ridge : float
        lambda of the closed form, relative to the mean squared profile norm.
    seed : int
        Shuffling of the SGD batches and of the validation split.
    validation_share : float
        SGD only: share of the samples held out for early stopping (0 disables it).
    """
    x, y, skipped = _check(twin_profiles, measured_profiles)
    n = x.shape[0]
    if method == "ridge":
        lam = ridge * float(np.mean(np.sum(x * x, axis=1)))
        gram = x.T @ x + lam * n * np.eye(NUM_ANGLE_BINS)
        m = np.linalg.solve(gram, x.T @ y).T
        losses = np.array([float(np.mean((x @ m.T - y) ** 2))])
    elif method == "sgd":
        if batch_size < 1 or learning_rate <= 0 or epochs < 1:
            raise ValueError("batch_size, learning_rate and epochs must be positive")
        if not 0.0 <= validation_share < 1.0:
            raise ValueError(f"validation_share must lie in [0, 1), got {validation_share}")
        rng = np.random.default_rng(seed)
        n_val = round(validation_share * n) if validation_share > 0 else 0
        n_val = min(n_val, n - 1)
        perm = rng.permutation(n)
        val, train = perm[:n_val], perm[n_val:]
        xt, yt = x[train], y[train]
        m = np.eye(NUM_ANGLE_BINS)
        velocity = np.zeros_like(m)
        losses = np.empty(int(epochs))
        best_m, best_val, best_epoch = m.copy(), np.inf, 0
        if n_val:
            best_val = float(np.mean((x[val] @ m.T - y[val]) ** 2))
        for e in range(int(epochs)):
            order = rng.permutation(len(train))
            for k in range(0, len(train), int(batch_size)):
                b = order[k : k + batch_size]
                err = xt[b] @ m.T - yt[b]  # (B, 180)
                grad = 2.0 * err.T @ xt[b] / len(b)  # d mean||.||^2 / dM (per sample)
                velocity = momentum * velocity - learning_rate * grad
                m = m + velocity
            losses[e] = float(np.mean((xt @ m.T - yt) ** 2))
            if n_val:
                v = float(np.mean((x[val] @ m.T - y[val]) ** 2))
                if v < best_val:
                    best_m, best_val, best_epoch = m.copy(), v, e + 1
        if n_val:
            m = best_m
    else:
        raise ValueError(f"method must be 'sgd' or 'ridge', got {method!r}")
    identity_loss = float(np.mean((x - y) ** 2))
    summary = {
        "samples": n,
        "skipped": skipped,
        "loss_identity": identity_loss,
        "loss_final": float(np.mean((x @ m.T - y) ** 2)),
    }
    if method == "sgd" and validation_share > 0:
        summary |= {
            "validation_samples": int(n_val),
            "best_epoch": int(best_epoch),
            "loss_validation": float(best_val),
        }
    return LinearAdaptation(m, method, dict(config or {}), losses, summary)


def _beam_ridge_solve(x: NDArray, y: NDArray, b: NDArray, lam: float) -> tuple[NDArray, float]:
    """(M / c, c) with M minimising ||x M^T b^T - y||^2 + l ||M^T - c I||^2.

    x : (n, 180) unit-peak profiles, y : (n, num_beams) unit-peak powers, b : (num_beams, 180)
    unit-peak patterns; c is the least-squares scale of the identity's beam powers x b^T to y and
    l = lam * n * (mean ||x||^2 / 180) * (trace(b^T b) / 180). Writing W = M^T, the optimum solves
    the Sylvester equation x^T x W b^T b + l W = x^T y b + l c I, diagonalised by the eigenvectors
    of x^T x and b^T b.
    """
    n = x.shape[0]
    c = _identity_scale(x, y, b)
    s_x, u = np.linalg.eigh(x.T @ x)
    s_b, v = np.linalg.eigh(b.T @ b)
    weight = (
        lam * n * (np.trace(x.T @ x) / (n * NUM_ANGLE_BINS)) * (np.trace(b.T @ b) / NUM_ANGLE_BINS)
    )
    rhs = x.T @ y @ b + weight * c * np.eye(NUM_ANGLE_BINS)
    w = u @ ((u.T @ rhs @ v) / (s_x[:, None] * s_b[None, :] + weight)) @ v.T
    return w.T / c, c


def _identity_scale(x: NDArray, y: NDArray, b: NDArray) -> float:
    """Least-squares scale c of the unadapted beam powers x b^T to y."""
    z = x @ b.T
    return float(np.sum(z * y) / np.sum(z * z))


def _beam_mse(x: NDArray, y: NDArray, b: NDArray, m: NDArray, scale: float) -> float:
    """Mean squared error of ``scale * x M^T b^T`` against the unit-peak beam powers y."""
    return float(np.mean((scale * (x @ m.T @ b.T) - y) ** 2))


def fit_beam_linear(
    twin_profiles: ArrayLike,
    measured_powers: ArrayLike,
    patterns: ArrayLike,
    config: dict | None = None,
    ridge: float | None = None,
    ridge_grid: tuple[float, ...] = RIDGE_GRID,
    folds: int = 5,
    seed: int = 0,
) -> LinearAdaptation:
    """Fit M so that the Eq. 2 beam powers of the adapted profiles match the measured ones (ours).

    Minimises ``sum_i ||normalise(y_i) - c b normalise(r_i) M^T||^2 + l ||M - I||^2`` in closed
    form, with y_i the measured beam powers, b the beam patterns (both scaled to unit peak; Eq. 2
    ranks are scale-free) and c the scale that fits the identity best. As the ridge weight grows,
    M tends to the identity (the unadapted twin); as it shrinks, to the least-squares map.

    Parameters
    ----------
    twin_profiles : array_like, shape (num_samples, 180)
        r_DT of the calibration samples (linear).
    measured_powers : array_like, shape (num_samples, num_beams)
        Measured linear beam powers y of the same samples; samples with any NaN are skipped
        (counted in the summary).
    patterns : array_like, shape (num_beams, 180)
        Beam power patterns b_k of the codebook the powers were measured with.
    config : dict, optional
        Configuration recorded with M.
    ridge : float, optional
        Relative ridge weight (see :data:`RIDGE_GRID`); None chooses it from ``ridge_grid`` by
        ``folds``-fold cross-validation of the held-out beam-power MSE.
    folds : int
        Cross-validation folds (at most the number of samples).
    seed : int
        Shuffling of the folds.

    Returns
    -------
    LinearAdaptation
        ``method="beam_ridge"``; ``summary`` holds the chosen ridge weight and the
        cross-validation loss of each grid value.
    """
    x = np.asarray(twin_profiles, dtype=np.float64)
    y = np.asarray(measured_powers, dtype=np.float64)
    b = np.asarray(patterns, dtype=np.float64)
    if b.ndim != 2 or b.shape[1] != NUM_ANGLE_BINS or not np.all(np.isfinite(b)):
        raise CalibrationError(
            f"patterns: expected finite (num_beams, {NUM_ANGLE_BINS}), got shape {b.shape}"
        )
    if x.ndim != 2 or x.shape[1] != NUM_ANGLE_BINS:
        raise CalibrationError(
            f"twin_profiles: expected shape (num_samples, {NUM_ANGLE_BINS}), got {x.shape}"
        )
    if y.ndim != 2 or y.shape != (x.shape[0], b.shape[0]):
        raise CalibrationError(
            f"measured_powers: expected shape ({x.shape[0]}, {b.shape[0]}) to match the profiles "
            f"and the codebook, got {y.shape}"
        )
    if np.any(y < 0):
        raise CalibrationError("measured_powers must be linear powers >= 0")
    ok = _usable(x, y, "profiles or powers")
    if int(folds) < 2:
        raise ValueError(f"folds must be >= 2, got {folds}")
    xs, ys = unit_peak(x[ok], fill=0.0), unit_peak(y[ok], fill=0.0)
    bs = b / np.max(np.abs(b))
    n = xs.shape[0]
    grid = tuple(float(v) for v in ridge_grid)
    if ridge is not None:
        grid = (float(ridge),)
    if not grid or any(not v > 0 for v in grid):
        raise ValueError(f"ridge weights must be positive, got {grid}")
    cv_losses: list[float] = []
    if len(grid) > 1:
        parts = np.array_split(np.random.default_rng(seed).permutation(n), min(int(folds), n))
        for lam in grid:
            err = 0.0
            for held in parts:
                train = np.setdiff1d(np.arange(n), held)
                m, c = _beam_ridge_solve(xs[train], ys[train], bs, lam)
                err += _beam_mse(xs[held], ys[held], bs, m, c) * held.size
            cv_losses.append(err / n)
        chosen = grid[int(np.argmin(cv_losses))]
    else:
        chosen = grid[0]
    m, c = _beam_ridge_solve(xs, ys, bs, chosen)
    final = _beam_mse(xs, ys, bs, m, c)
    summary = {
        "samples": n,
        "skipped": int((~ok).sum()),
        "ridge": chosen,
        "ridge_grid": list(grid),
        "cv_losses": cv_losses,
        "loss_identity": _beam_mse(xs, ys, bs, np.eye(NUM_ANGLE_BINS), _identity_scale(xs, ys, bs)),
        "loss_final": final,
    }
    return LinearAdaptation(m, "beam_ridge", dict(config or {}), np.array([final]), summary)
