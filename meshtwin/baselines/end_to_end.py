"""End-to-end baseline (the paper's Section V-B): camera image + UE azimuth -> angular profile.

A multi-modal network replaces the digital twin and the channel simulator jointly:

- **image branch**: a ResNet-18 whose final projection is a linear layer to 180 features;
- **GPS branch**: the UE azimuth from the BS boresight [deg] (computed from the UE's GPS fix and the
  BS pose, e.g. with :func:`meshtwin.baselines.gps_los.ue_azimuth_deg`), encoded as a Gaussian bump
  on the 180-bin angular grid (:func:`gps_encoding`), then a linear layer 180 -> 180;
- **fusion**: concatenation (360) and a two-layer MLP 360 -> hidden -> ReLU -> 180.

The output is the predicted angular power profile on the grid alpha_j = -90 + j deg (linear
power), **normalised to unit peak**: the network is trained on the target profiles divided by their
maximum, so the predictions are relative powers (the beam ranking of Eq. 2 does not depend on the
scale). The output layer is linear, so a prediction may be slightly negative in places.

Training follows the paper: mean-squared-error loss and Adam with a learning rate of 1e-3. The
loss is the mean over the batch *and* the 180 bins, i.e. the paper's Eq. 3 divided by 180; Adam is
invariant to that constant factor (up to its epsilon).

The ResNet-18 is defined in this package (torchvision is not a dependency) and **randomly
initialised**: no ImageNet weights can be downloaded in this project's environment. The images are
still normalised with the ImageNet mean and standard deviation (:func:`prepare_images`), the usual
input convention.

PyTorch is an optional dependency (the ``e2e`` extra). This module imports without it; the torch
classes (:class:`ResNet18`, :class:`BasicBlock`, :class:`EndToEndNet`, defined in
:mod:`meshtwin.baselines._e2e_net`) are imported on first access, and training, prediction and
loading raise an :class:`ImportError` naming the extra when torch is missing.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin._io import atomic_write
from meshtwin.baselines._e2e_checks import (
    MIN_IMAGE_SIDE_PX,  # noqa: F401 - re-exported
    _check_azimuth,
    _check_image_size,
    _check_images,
)
from meshtwin.baselines._threads import TorchThreads
from meshtwin.beams.array import angle_grid_deg
from meshtwin.constants import IMAGENET_MEAN, IMAGENET_STD, NUM_ANGLE_BINS

__all__ = [
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "BasicBlock",  # noqa: F822 - torch classes, imported on first access by __getattr__
    "E2EConfig",
    "E2EModel",
    "EndToEndNet",  # noqa: F822
    "ResNet18",  # noqa: F822
    "gps_encoding",
    "prepare_images",
    "train_end_to_end",
]

_FORMAT = "meshtwin.e2e/1"
_TORCH_CLASSES = ("BasicBlock", "ResNet18", "EndToEndNet")

#: Called after every epoch with (epoch, epochs, mean training loss), epoch counted from 1.
ProgressCallback = Callable[[int, int, float], None]


# --------------------------------------------------------------------------------------------
# torch, lazily
# --------------------------------------------------------------------------------------------


def _import_torch():
    try:
        import torch
    except ImportError as exc:  # pragma: no cover - exercised in a subprocess by the tests
        raise ImportError(
            "meshtwin.baselines.end_to_end needs PyTorch, the optional 'e2e' extra: "
            "run `pip install -e .[e2e]` (or `make test`, which installs it)"
        ) from exc
    return torch


@functools.cache
def _torch_classes() -> dict[str, type]:
    _import_torch()  # the ImportError naming the 'e2e' extra when torch is missing
    from meshtwin.baselines import _e2e_net

    return {name: getattr(_e2e_net, name) for name in _TORCH_CLASSES}


def __getattr__(name: str) -> Any:
    if name in _TORCH_CLASSES:
        return _torch_classes()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_TORCH_CLASSES))


# --------------------------------------------------------------------------------------------
# configuration and inputs
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class E2EConfig:
    """Training configuration of the end-to-end baseline.

    Attributes
    ----------
    image_size : (int, int)
        Network input height x width [px] (images are resized to it by :func:`prepare_images`).
    epochs : int
        Passes over the training set.
    batch_size : int
        Samples per Adam step.
    learning_rate : float
        Adam learning rate (the paper's 1e-3).
    seed : int
        Seeds the weight initialisation (torch) and the shuffling (NumPy).
    hidden : int
        Hidden width of the fusion MLP.
    gps_sigma_deg : float
        Width [deg] of the Gaussian bump encoding the UE azimuth.
    num_threads : int
        CPU threads torch uses while training and predicting (restored afterwards).
    """

    image_size: tuple[int, int] = (128, 224)
    epochs: int = 15
    batch_size: int = 32
    learning_rate: float = 1e-3
    seed: int = 0
    hidden: int = 256
    gps_sigma_deg: float = 2.0
    num_threads: int = 2

    def __post_init__(self) -> None:
        object.__setattr__(self, "image_size", _check_image_size(self.image_size))
        for name in ("epochs", "batch_size", "hidden", "num_threads"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise ValueError(f"{name}: expected a positive integer, got {v!r}")
            object.__setattr__(self, name, int(v))
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer):
            raise ValueError(f"seed: expected an integer, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))
        for name in ("learning_rate", "gps_sigma_deg"):
            v = getattr(self, name)
            if not (isinstance(v, int | float | np.floating) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a positive number, got {v!r}")
            object.__setattr__(self, name, float(v))

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["image_size"] = list(self.image_size)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> E2EConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"config: unknown keys {sorted(unknown)}")
        d = dict(d)
        if "image_size" in d:
            d["image_size"] = tuple(d["image_size"])
        return cls(**d)


def gps_encoding(azimuth_deg: ArrayLike, sigma_deg: float = 2.0) -> NDArray:
    """The GPS branch's input: a Gaussian bump of peak 1 at each azimuth on the 180-bin grid.

    Parameters
    ----------
    azimuth_deg : array_like, shape (N,)
        UE azimuth from the BS boresight [deg], counter-clockwise. Values outside the grid
        (-90..89 deg) give a truncated (or vanishing) bump; there is no wrap-around.
    sigma_deg : float
        Standard deviation of the bump [deg].

    Returns
    -------
    ndarray, shape (N, 180), float64
        exp(-(alpha_j - azimuth)^2 / (2 sigma^2)). The network computes the same in torch.
    """
    az = np.asarray(azimuth_deg, dtype=np.float64)
    if az.ndim != 1:
        raise ValueError(f"azimuth_deg: expected shape (N,), got {az.shape}")
    if not (math.isfinite(sigma_deg) and sigma_deg > 0):
        raise ValueError(f"sigma_deg: expected a positive number, got {sigma_deg!r}")
    d = (angle_grid_deg()[None, :] - az[:, None]) / sigma_deg
    return np.exp(-0.5 * d * d)


def prepare_images(
    paths: Sequence[str | os.PathLike[str]], image_size: tuple[int, int] = (128, 224)
) -> NDArray:
    """Load camera images as the network's input: RGB, resized, scaled and ImageNet-normalised.

    Parameters
    ----------
    paths : sequence of path-like
        Image files (anything Pillow reads; grey or RGBA images are converted to RGB).
    image_size : (int, int)
        Output height and width [px]; the resize is bilinear and ignores the aspect ratio.

    Returns
    -------
    ndarray, shape (N, 3, H, W), float32
        (pixel / 255 - mean) / std per channel, with :data:`IMAGENET_MEAN` and
        :data:`IMAGENET_STD`.
    """
    from PIL import Image

    h, w = _check_image_size(image_size)
    if isinstance(paths, str | os.PathLike):
        raise ValueError(f"paths: expected a sequence of image paths, got a single path {paths!r}")
    paths = list(paths)
    out = np.empty((len(paths), 3, h, w), dtype=np.float32)
    mean = np.asarray(IMAGENET_MEAN, dtype=np.float32)[:, None, None]
    std = np.asarray(IMAGENET_STD, dtype=np.float32)[:, None, None]
    for i, p in enumerate(paths):
        with Image.open(p) as im:
            rgb = im.convert("RGB").resize((w, h), Image.Resampling.BILINEAR)
        a = np.asarray(rgb, dtype=np.float32).transpose(2, 0, 1) / np.float32(255.0)
        out[i] = (a - mean) / std
    return out


# --------------------------------------------------------------------------------------------
# model
# --------------------------------------------------------------------------------------------


class E2EModel:
    """A trained end-to-end network with its configuration, loss curve and training summary.

    Attributes
    ----------
    module : EndToEndNet
        The network, in eval mode (BatchNorm uses its running statistics).
    config : E2EConfig
    loss_curve : list of float
        Mean training loss (per-bin MSE on unit-peak targets) of every epoch.
    summary : dict
        ``num_samples``, ``num_trained``, ``num_skipped_nonfinite`` (non-finite target or
        azimuth), ``num_skipped_zero_peak`` (target peak <= 0), ``num_parameters``,
        ``steps``, ``train_time_s``, ``initial_loss``, ``final_loss``.
    """

    def __init__(
        self,
        module: Any,
        config: E2EConfig,
        loss_curve: Sequence[float] = (),
        summary: dict[str, Any] | None = None,
    ):
        self.module = module.eval()
        self.config = config
        self.loss_curve = [float(v) for v in loss_curve]
        self.summary = dict(summary or {})

    def predict(self, images: ArrayLike, azimuth_deg: ArrayLike, batch_size: int = 64) -> NDArray:
        """Predicted angular profiles, unit-peak scale.

        Parameters
        ----------
        images : array_like, shape (N, 3, H, W), float
            Normalised images of the configured size (:func:`prepare_images`).
        azimuth_deg : array_like, shape (N,)
            UE azimuth from the BS boresight [deg]. Rows with a non-finite azimuth (no GPS fix)
            come back as NaN.
        batch_size : int
            Samples per forward pass.

        Returns
        -------
        ndarray, shape (N, 180), float64
        """
        torch = _import_torch()
        x = _check_images(images, self.config.image_size)
        az = _check_azimuth(azimuth_deg, x.shape[0])
        if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
            raise ValueError(f"batch_size: expected a positive integer, got {batch_size!r}")
        out = np.full((x.shape[0], NUM_ANGLE_BINS), np.nan)
        ok = np.flatnonzero(np.isfinite(az))
        self.module.eval()
        with TorchThreads(torch, self.config.num_threads), torch.inference_mode():
            for s in range(0, ok.size, batch_size):
                idx = ok[s : s + batch_size]
                y = self.module(
                    torch.from_numpy(x[idx]), torch.from_numpy(az[idx].astype(np.float32))
                )
                out[idx] = y.numpy().astype(np.float64)
        return out

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the weights (``torch.save`` of the state dict) to ``path`` and the configuration,
        loss curve and summary to ``<path>.json``, each atomically. Returns ``path``."""
        torch = _import_torch()
        p = Path(path)
        with atomic_write(p, "wb") as f:
            torch.save(self.module.state_dict(), f)
        meta = {
            "format": _FORMAT,
            "config": self.config.to_dict(),
            "loss_curve": self.loss_curve,
            "summary": self.summary,
        }
        with atomic_write(_meta_path(p)) as f:
            json.dump(meta, f, indent=1)
        return p

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> E2EModel:
        """Read a model written by :meth:`save`: weights at ``path``, metadata at ``<path>.json``.

        Raises FileNotFoundError when either file is missing.
        """
        torch = _import_torch()
        p = Path(path)
        meta_p = _meta_path(p)
        if not p.is_file():
            raise FileNotFoundError(f"path: no model weights at {p}")
        if not meta_p.is_file():
            raise FileNotFoundError(f"path: no model metadata at {meta_p} (written by save)")
        meta = json.loads(meta_p.read_text(encoding="utf-8"))
        if meta.get("format") != _FORMAT:
            raise ValueError(f"{meta_p}: expected format {_FORMAT!r}, got {meta.get('format')!r}")
        config = E2EConfig.from_dict(meta["config"])
        module = _new_network(config)
        state = torch.load(p, map_location="cpu", weights_only=True)
        module.load_state_dict(state)
        return cls(module, config, meta.get("loss_curve", ()), meta.get("summary"))


def _meta_path(p: Path) -> Path:
    return p.with_name(p.name + ".json")


def _adam(torch, net, lr: float):
    """Adam, fused (several times faster on CPU) where this torch build supports it."""
    try:
        return torch.optim.Adam(net.parameters(), lr=lr, fused=True)
    except (RuntimeError, TypeError, ValueError):  # pragma: no cover - older or exotic builds
        return torch.optim.Adam(net.parameters(), lr=lr)


def _new_network(config: E2EConfig):
    return _torch_classes()["EndToEndNet"](
        config.image_size, hidden=config.hidden, gps_sigma_deg=config.gps_sigma_deg
    )


def train_end_to_end(
    images: ArrayLike,
    azimuth_deg: ArrayLike,
    target_profiles: ArrayLike,
    config: E2EConfig | None = None,
    progress: ProgressCallback | None = None,
) -> E2EModel:
    """Train the end-to-end network on (image, UE azimuth) -> angular profile.

    Parameters
    ----------
    images : array_like, shape (N, 3, H, W), float
        Normalised images of size ``config.image_size`` (:func:`prepare_images`).
    azimuth_deg : array_like, shape (N,)
        UE azimuth from the BS boresight [deg], counter-clockwise.
    target_profiles : array_like, shape (N, 180)
        Ground-truth angular power profiles, linear. Each is divided by its maximum (unit peak)
        before training. Samples with a non-finite target or azimuth, or a target peak <= 0, are
        skipped and counted in the model's summary.
    config : E2EConfig, optional
        Defaults to ``E2EConfig()``.
    progress : callable, optional
        ``progress(epoch, epochs, mean_loss)`` after every epoch (epoch counted from 1).

    Returns
    -------
    E2EModel
        The trained network in eval mode. Training is deterministic for a given seed, data and
        thread count: the weights are initialised under ``torch.manual_seed(config.seed)`` (in
        a forked RNG, the global torch RNG is left as it was) and the batches are shuffled by
        ``numpy.random.default_rng(config.seed)``. A final batch of a single sample is merged
        into the previous one (BatchNorm needs more than one value per channel).
    """
    torch = _import_torch()
    config = E2EConfig() if config is None else config
    if not isinstance(config, E2EConfig):
        raise ValueError(f"config: expected an E2EConfig, got {type(config).__name__}")
    x = _check_images(images, config.image_size)
    n = x.shape[0]
    az = _check_azimuth(azimuth_deg, n)
    y = np.asarray(target_profiles, dtype=np.float64)
    if y.shape != (n, NUM_ANGLE_BINS):
        raise ValueError(f"target_profiles: expected shape ({n}, {NUM_ANGLE_BINS}), got {y.shape}")

    finite = np.all(np.isfinite(y), axis=1) & np.isfinite(az)
    peak = np.where(finite, np.max(np.where(np.isfinite(y), y, 0.0), axis=1), 0.0)
    positive = finite & (peak > 0)
    keep = np.flatnonzero(positive)
    if keep.size == 0:
        raise ValueError(
            f"target_profiles: none of the {n} samples has a finite target with a positive peak "
            "and a finite azimuth"
        )
    y_norm = (y[keep] / peak[keep, None]).astype(np.float32)
    az_t = torch.from_numpy(az[keep].astype(np.float32))
    y_t = torch.from_numpy(y_norm)

    t0 = time.perf_counter()
    rng = np.random.default_rng(config.seed)
    loss_curve: list[float] = []
    steps = 0
    with TorchThreads(torch, config.num_threads), torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        net = _new_network(config)
        net.train()
        opt = _adam(torch, net, config.learning_rate)
        m = keep.size
        for epoch in range(1, config.epochs + 1):
            order = rng.permutation(m)
            batches = [order[s : s + config.batch_size] for s in range(0, m, config.batch_size)]
            if len(batches) > 1 and batches[-1].size == 1:
                batches[-2] = np.concatenate(batches[-2:])
                batches.pop()
            total = 0.0
            for b in batches:
                xb = torch.from_numpy(x[keep[b]])
                pred = net(xb, az_t[b])
                loss = torch.nn.functional.mse_loss(pred, y_t[b])
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                steps += 1
                total += float(loss.detach()) * b.size
            loss_curve.append(total / m)
            if progress is not None:
                progress(epoch, config.epochs, loss_curve[-1])
    net.eval()
    summary = {
        "num_samples": int(n),
        "num_trained": int(keep.size),
        "num_skipped_nonfinite": int(np.count_nonzero(~finite)),
        "num_skipped_zero_peak": int(np.count_nonzero(finite & ~positive)),
        "num_parameters": int(sum(p.numel() for p in net.parameters())),
        "steps": steps,
        "train_time_s": time.perf_counter() - t0,
        "initial_loss": loss_curve[0],
        "final_loss": loss_curve[-1],
    }
    return E2EModel(net, config, loss_curve, summary)
