"""Position-trained beam predictors: what a practitioner fits first on a site's own labelled
samples (DeepSense 6G's position-aided beam prediction, the 2022 challenge's GPS baseline).

Both map a UE's features (its GPS position in the BS frame [m] and its unit direction of
motion, :func:`features`) to the 64 L2 beam powers, as each training sample's powers in dB
relative to its best beam (:func:`relative_db`, floored at :data:`FLOOR_DB`), and rank the beams
by the prediction:

* :func:`fit_knn`: the mean relative powers of the k nearest training samples;
* :func:`fit_mlp`: a small multilayer perceptron (torch, CPU) regressing the relative powers.

Hyper-parameters (k and the weight of the direction for the kNN; width, weight decay and epochs
for the MLP) are chosen by cross-validation inside the training samples, the folds split by
pass (:func:`pass_folds`): samples of one pass, 0.1 s apart, are near copies of each other, and
a fold that splits a pass would choose k = 1.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.baselines._threads import TorchThreads

__all__ = [
    "CV_FOLDS",
    "FLOOR_DB",
    "KNN_DIRECTION_WEIGHTS_M",
    "KNN_NEIGHBOURS",
    "KnnModel",
    "MlpModel",
    "features",
    "fit_knn",
    "fit_mlp",
    "pass_folds",
    "relative_db",
]

#: Relative beam powers below this are set to it [dB]: the measured codebook's side lobes lie
#: 13-30 dB below its peak, and the noise floor of a weak sample below them; beams this far down
#: are never among a top 3.
FLOOR_DB = -30.0

#: Folds of the cross-validation (fewer where there are fewer passes).
CV_FOLDS = 5

#: Neighbour counts the kNN's cross-validation chooses from (powers of 2 up to a pass's length).
KNN_NEIGHBOURS = (1, 2, 4, 8, 16, 32)

#: Weights of the unit direction of motion against the position in the kNN's distance [m per
#: unit]: 0 (position alone), or opposite directions one or two lane widths apart (3.5 m, the
#: usual urban lane).
KNN_DIRECTION_WEIGHTS_M = (0.0, 3.5, 7.0)

#: The MLP's candidates: (hidden width, weight decay); the cross-validation chooses one.
MLP_CONFIGS = ((32, 1e-4), (32, 1e-2), (128, 1e-4), (128, 1e-2))

#: The MLP's largest number of epochs (full-batch Adam), its learning rate (Adam's usual 1e-3
#: times 10 for full batches of a few hundred samples), and the epochs without a better
#: validation loss after which a fold stops: a generous cap that early stopping ends sooner.
MLP_MAX_EPOCHS = 600
MLP_LEARNING_RATE = 1e-2
MLP_PATIENCE = 40

#: torch threads of the MLP's training and prediction, set for them only
#: (:class:`~meshtwin.baselines._threads.TorchThreads`): the net is too small to gain from more,
#: and one thread sums in the same order on every machine.
MLP_THREADS = 1


def relative_db(powers: ArrayLike) -> NDArray:
    """Each sample's beam powers in dB relative to its strongest beam, floored at
    :data:`FLOOR_DB` (NaN or non-positive powers: the floor).

    Parameters
    ----------
    powers : array_like, shape (n, num_beams)
        Linear powers (any unit).

    Returns
    -------
    ndarray, shape (n, num_beams)
    """
    p = np.asarray(powers, dtype=np.float64)
    ok = np.isfinite(p) & (p > 0)
    peak = np.max(np.where(ok, p, 0.0), axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        db = 10.0 * np.log10(np.where(ok, p, 0.0) / peak)
    return np.where(np.isfinite(db), np.maximum(db, FLOOR_DB), FLOOR_DB)


def features(position_bs_m: ArrayLike, direction_bs: ArrayLike) -> NDArray:
    """The predictors' input: (x, y) position in the BS frame [m] and the unit direction of
    motion (ux, uy) (0, 0 where unknown), shape (n, 4)."""
    pos = np.asarray(position_bs_m, dtype=np.float64).reshape(-1, 2)
    d = np.asarray(direction_bs, dtype=np.float64).reshape(-1, 2)
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = np.where(norm > 0, d / norm, 0.0)
    return np.concatenate([pos, unit], axis=1)


def pass_folds(passes: ArrayLike, n_folds: int = CV_FOLDS) -> list[tuple[NDArray, NDArray]]:
    """Cross-validation folds that keep each pass whole: (train rows, validation rows) pairs.

    Passes are dealt to the folds in order of their first sample (every ``n_folds``-th pass to
    one fold), so that each fold spans the whole recording. A single pass is split in time
    into its first and second half, as the benchmark splits a single-pass scenario; fewer
    than 2 samples: no fold.
    """
    p = np.asarray(passes)
    ids = list(dict.fromkeys(p.tolist()))  # in order of first appearance
    if len(ids) == 1 and p.size >= 2:
        half = np.arange(p.size) < p.size // 2
        return [
            (np.nonzero(half)[0], np.nonzero(~half)[0]),
            (np.nonzero(~half)[0], np.nonzero(half)[0]),
        ]
    k = min(int(n_folds), len(ids))
    if k < 2:
        return []
    out = []
    for f in range(k):
        val = np.isin(p, ids[f::k])
        out.append((np.nonzero(~val)[0], np.nonzero(val)[0]))
    return out


def _dba(pred_db: NDArray, true_db: NDArray) -> float:
    from meshtwin.metrics import dba_score, rank_beams

    return dba_score(rank_beams(pred_db)[:, :3], np.argmax(true_db, axis=1))


# --- kNN ---------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class KnnModel:
    """A fitted kNN: training features (m, 4) and relative powers (m, B) [dB], the neighbours
    ``k``, the direction's weight [m], and the cross-validation's DBA per candidate."""

    x: NDArray
    y: NDArray
    k: int
    direction_weight_m: float
    cv: dict

    def predict(self, x: ArrayLike) -> NDArray:
        """Predicted relative powers (n, B) [dB] for features (n, 4)."""
        return _knn(
            self.x, self.y, np.asarray(x, dtype=np.float64), self.k, self.direction_weight_m
        )


def _knn(x_tr: NDArray, y_tr: NDArray, x: NDArray, k: int, weight_m: float) -> NDArray:
    scale = np.array([1.0, 1.0, weight_m, weight_m])
    d = np.linalg.norm((x[:, None, :] - x_tr[None, :, :]) * scale, axis=2)  # (n, m)
    k = min(int(k), len(x_tr))
    near = np.argsort(d, axis=1, kind="stable")[:, :k]
    return y_tr[near].mean(axis=1)


def fit_knn(x: ArrayLike, powers: ArrayLike, passes: ArrayLike) -> KnnModel:
    """Fit the kNN, its k and direction weight chosen by pass-wise cross-validation (DBA).

    Parameters
    ----------
    x : array_like, shape (m, 4)
        Training features (:func:`features`).
    powers : array_like, shape (m, num_beams)
        Their measured linear powers.
    passes : array_like, shape (m,)
        Each training sample's pass (its ``seq_index``).

    Raises
    ------
    ValueError
        Without a training sample.
    """
    x = np.asarray(x, dtype=np.float64)
    y = relative_db(powers)
    if len(x) == 0:
        raise ValueError("fit_knn: no training sample")
    folds = pass_folds(passes)
    cv = {}
    for k in KNN_NEIGHBOURS:
        for w in KNN_DIRECTION_WEIGHTS_M:
            if folds:
                scores = [_dba(_knn(x[tr], y[tr], x[va], k, w), y[va]) for tr, va in folds]
                cv[(k, w)] = float(np.mean(scores))
    best = max(cv, key=cv.get) if cv else (1, 0.0)  # a single sample: itself
    return KnnModel(
        x, y, int(best[0]), float(best[1]), {f"k={k} w={w:g}": v for (k, w), v in cv.items()}
    )


# --- MLP ---------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class MlpModel:
    """A fitted MLP: the network, the features' mean and scale, the chosen configuration
    ``(hidden, weight_decay, epochs)`` and the cross-validation's DBA per configuration."""

    net: object
    mean: NDArray
    scale: NDArray
    config: tuple
    cv: dict

    def predict(self, x: ArrayLike) -> NDArray:
        """Predicted relative powers (n, B) [dB] for features (n, 4)."""
        import torch

        z = (np.asarray(x, dtype=np.float64) - self.mean) / self.scale
        with TorchThreads(torch, MLP_THREADS), torch.no_grad():
            return self.net(torch.as_tensor(z, dtype=torch.float32)).numpy().astype(np.float64)


def _train_mlp(x, y, hidden, decay, seed, epochs, val=None):
    """Full-batch Adam on the MSE; with ``val`` (x, y) early-stopped on it. Returns (net, the
    epoch count with the best validation loss, or ``epochs``)."""
    import torch

    torch.manual_seed(int(seed))
    net = torch.nn.Sequential(
        torch.nn.Linear(x.shape[1], hidden),
        torch.nn.ReLU(),
        torch.nn.Linear(hidden, hidden),
        torch.nn.ReLU(),
        torch.nn.Linear(hidden, y.shape[1]),
    )
    opt = torch.optim.Adam(net.parameters(), lr=MLP_LEARNING_RATE, weight_decay=decay)
    xt, yt = torch.as_tensor(x, dtype=torch.float32), torch.as_tensor(y, dtype=torch.float32)
    if val is not None:
        xv = torch.as_tensor(val[0], dtype=torch.float32)
        yv = torch.as_tensor(val[1], dtype=torch.float32)
    best, best_epoch = np.inf, epochs
    for epoch in range(1, epochs + 1):
        opt.zero_grad()
        loss = torch.mean((net(xt) - yt) ** 2)
        loss.backward()
        opt.step()
        if val is not None:
            with torch.no_grad():
                v = float(torch.mean((net(xv) - yv) ** 2))
            if v < best:
                best, best_epoch = v, epoch
            elif epoch - best_epoch >= MLP_PATIENCE:
                break
    return net, best_epoch


def fit_mlp(x: ArrayLike, powers: ArrayLike, passes: ArrayLike, seed: int = 0) -> MlpModel:
    """Fit the MLP: each configuration of :data:`MLP_CONFIGS` cross-validated by pass (early
    stopping on the held-out fold), the best refitted on every sample for its folds' mean
    best epoch count.

    Parameters are those of :func:`fit_knn`, and ``seed`` (the weights' initialisation).
    """
    import torch

    x = np.asarray(x, dtype=np.float64)
    y = relative_db(powers)
    if len(x) == 0:
        raise ValueError("fit_mlp: no training sample")
    mean = x.mean(axis=0)
    scale = np.where(x.std(axis=0) > 0, x.std(axis=0), 1.0)
    z = (x - mean) / scale
    folds = pass_folds(passes)
    cv, epochs = {}, {}
    with TorchThreads(torch, MLP_THREADS):
        for hidden, decay in MLP_CONFIGS:
            scores, best_epochs = [], []
            for tr, va in folds:
                net, ep = _train_mlp(
                    z[tr], y[tr], hidden, decay, seed, MLP_MAX_EPOCHS, (z[va], y[va])
                )
                with torch.no_grad():
                    pred = net(torch.as_tensor(z[va], dtype=torch.float32)).numpy()
                scores.append(_dba(pred, y[va]))
                best_epochs.append(ep)
            if folds:
                cv[(hidden, decay)] = float(np.mean(scores))
                epochs[(hidden, decay)] = round(float(np.mean(best_epochs)))
        best = max(cv, key=cv.get) if cv else MLP_CONFIGS[0]
        n_epochs = epochs.get(best, MLP_PATIENCE)  # a single sample: a few steps
        net, _ = _train_mlp(z, y, best[0], best[1], seed, n_epochs)
        net.eval()
    cv_record = {f"hidden={h} decay={d:g}": v for (h, d), v in cv.items()}
    return MlpModel(net, mean, scale, (best[0], best[1], n_epochs), cv_record)
