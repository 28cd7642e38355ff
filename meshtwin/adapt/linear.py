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

from meshtwin._io import atomic_write
from meshtwin.constants import NUM_ANGLE_BINS

__all__ = [
    "MIN_CALIBRATION_SAMPLES",
    "CalibrationError",
    "LinearAdaptation",
    "fit_linear",
    "normalise_profiles",
]

#: Fewer usable calibration samples than this is refused.
MIN_CALIBRATION_SAMPLES = 10


class CalibrationError(ValueError):
    """The calibration set cannot support a fit (too small, wrong shape, other codebook)."""


def normalise_profiles(profiles: ArrayLike) -> NDArray:
    """Divide each profile (num_samples, 180) by its peak absolute value (rows of 0 stay 0)."""
    p = np.asarray(profiles, dtype=np.float64)
    peak = np.max(np.abs(p), axis=-1, keepdims=True)
    return np.divide(p, peak, out=np.zeros_like(p), where=peak > 0)


@dataclasses.dataclass(frozen=True)
class LinearAdaptation:
    """A fitted map M and what it was fitted for.

    Attributes
    ----------
    matrix : ndarray, shape (180, 180)
        adapted = normalise(r_DT) @ M.T.
    method : str
        ``"sgd"`` or ``"ridge"``.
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
        return normalise_profiles(profiles) @ self.matrix.T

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
        meta = json.loads(p.with_suffix(".json").read_text(encoding="utf-8"))
        with np.load(p.with_suffix(".npz")) as z:
            return cls(
                np.array(z["matrix"]),
                meta["method"],
                meta["config"],
                np.array(z["loss_curve"]),
                meta["summary"],
            )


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
    ok = np.all(np.isfinite(x), axis=1) & np.all(np.isfinite(y), axis=1)
    ok &= (np.abs(x).max(axis=1) > 0) & (np.abs(y).max(axis=1) > 0)
    if ok.sum() < MIN_CALIBRATION_SAMPLES:
        raise CalibrationError(
            f"only {int(ok.sum())} usable calibration samples (of {x.shape[0]}; samples with NaN "
            f"or all-zero profiles are skipped); at least {MIN_CALIBRATION_SAMPLES} are needed"
        )
    return normalise_profiles(x[ok]), normalise_profiles(y[ok]), int((~ok).sum())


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
