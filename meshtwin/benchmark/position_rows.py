"""The position-trained rows (:mod:`meshtwin.baselines.position`): what a practitioner with the
site's own labelled samples fits first.

=================  ===============================================================================
``gps_knn``        the mean relative beam powers of the k nearest training samples in position
                   (and direction of motion); k by pass-wise cross-validation
``gps_mlp``        a small MLP from position and direction to the relative beam powers; width,
                   weight decay and epochs by pass-wise cross-validation
=================  ===============================================================================

Each scenario has its own model, trained on its own labelled samples: a seen scenario's train
split and its calibration samples; the unseen ``synth31``'s calibration samples only (its site
data: no train split); with ``BenchmarkConfig.site_samples`` = N, the first N of them in time
order. The input is the UE's GPS track fit at the sample
(``BenchmarkConfig.mesh_gps_track_fixes``, as ``gps_los_track``), in the BS frame.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from meshtwin.benchmark.methods import MethodContext, Prediction, Rankings, register

__all__ = ["scenario_training_keys", "ue_features"]


def ue_features(data, keys, track_fixes: int) -> NDArray:
    """The position rows' input of each sample: the fitted track position in the BS frame [m]
    and its unit direction of motion ((0, 0) where the track has no known heading), (n, 4)."""
    from meshtwin.baselines.position import features
    from meshtwin.gps import latlon_to_enu
    from meshtwin.ue_track import track_for_row

    pos, direction = [], []
    for name, row in keys:
        ds = data.dataset(name)
        site = ds.site
        fix, track, _ = track_for_row(ds, int(row), track_fixes)
        pts = np.vstack([fix[None], track])
        enu = latlon_to_enu(pts[:, 0], pts[:, 1], *site.bs_latlon_deg)
        bs = site.bs.world_to_bs(np.column_stack([enu[:, 0], enu[:, 1], np.zeros(len(pts))]))
        pos.append(bs[0, :2])
        direction.append(bs[-1, :2] - bs[1, :2] if len(track) >= 2 else np.zeros(2))
    return features(np.array(pos).reshape(-1, 2), np.array(direction).reshape(-1, 2))


def scenario_training_keys(data, name: str, limit: int | None = None) -> list:
    """A scenario's labelled samples in time order (dataset row order): its train split and its
    calibration samples, each once; with ``limit``, the first ``limit`` of them."""
    s = next(s for s in data.scenarios if s.name == name)
    rows = {int(r) for r in s.train} | {int(r) for n, r in data.cal_keys if n == name}
    keys = [(name, r) for r in sorted(rows)]
    return keys if limit is None else keys[: int(limit)]


def _position_row(ctx: MethodContext, seed: int, kind: str) -> Prediction:
    from meshtwin.baselines.position import fit_knn, fit_mlp
    from meshtwin.metrics import rank_beams
    from meshtwin.tasks import measured_profiles, rank_from_profiles

    data, fixes = ctx.data, ctx.cfg.mesh_gps_track_fixes
    keys = list(data.test_keys)
    l2 = np.zeros((len(keys), data.l2.num_beams), dtype=np.int64)
    l1 = np.zeros((len(keys), data.l1.num_beams), dtype=np.int64)
    for s in data.scenarios:
        train = scenario_training_keys(data, s.name, ctx.cfg.site_samples)
        if not train:
            raise ValueError(
                f"{kind}: scenario {s.name} has no labelled sample (no train split and no "
                "calibration sample, or site_samples=0) to train on"
            )
        labelled_x, test_x = ctx.cached(
            f"position-features-{s.name}",
            lambda s=s: (
                ue_features(data, scenario_training_keys(data, s.name), fixes),
                ue_features(data, [k for k in keys if k[0] == s.name], fixes),
            ),
        )
        t0 = time.perf_counter()
        x = labelled_x[: len(train)]  # the first N of the labelled samples (site_samples)
        powers = np.stack([data.powers(k) for k in train])
        passes = [int(data.dataset(n).seq_index[r]) for n, r in train]
        if kind == "gps_knn":
            model = fit_knn(x, powers, passes)
            chosen = f"k={model.k}, direction weight {model.direction_weight_m:g} m"
        else:
            model = fit_mlp(x, powers, passes, seed=seed)
            h, decay, epochs = model.config
            chosen = f"width {h}, weight decay {decay:g}, {epochs} epochs"
        seconds = time.perf_counter() - t0
        ctx.log(
            f"{kind}: {s.name} seed {seed}: trained on {len(train)} samples in {seconds:.1f} s "
            f"({chosen}, by cross-validation over passes)"
        )
        sel = np.array([k[0] == s.name for k in keys])
        if not sel.any():
            continue
        pred_db = model.predict(test_x)
        l2[sel] = rank_beams(pred_db)
        profiles = measured_profiles(10.0 ** (pred_db / 10.0), data.l2.patterns)
        l1[sel] = rank_from_profiles(profiles, data.l1.patterns)
    return Prediction(Rankings(l2, l1))


@register(
    "gps_knn", label="GPS-kNN (site-trained)", trained_on="train+calibration", stochastic=False
)
def _gps_knn(ctx: MethodContext, seed: int) -> Prediction:
    return _position_row(ctx, seed, "gps_knn")


@register(
    "gps_mlp", label="GPS-MLP (site-trained)", trained_on="train+calibration", stochastic=True
)
def _gps_mlp(ctx: MethodContext, seed: int) -> Prediction:
    return _position_row(ctx, seed, "gps_mlp")
