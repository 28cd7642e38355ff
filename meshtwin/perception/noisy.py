"""The ``noisy`` perception backend: the oracle, degraded the way real networks fail.

Monocular depth networks and instance segmenters do not fail like white noise. Their depth is
off by a global scale (and a small shift) and by a smooth, low-frequency field. It is blurred
across object edges, which leaves "flying pixels" between a foreground object and the background
behind it, and it has a little per-pixel noise. Their masks bleed into the background or are
eroded; they miss objects (small ones most often), report spurious blobs, mistake a van for a
car, and give scores below 1. :func:`degrade` applies each of these effects to a
:class:`~meshtwin.perception.base.PerceptionResult`, as configured by a :class:`NoiseConfig`;
:func:`noisy_perception` is the oracle followed by :func:`degrade`. Pure NumPy/SciPy and
deterministic given the seed; each effect draws from its own random stream, so switching one
effect on or off does not change the draws of the others.

Order of the effects
--------------------
Instance and mask effects (on the id image):

1. **misses**: each instance is dropped with probability ``miss_prob`` (instances under
   ``small_px`` pixels with ``max(miss_prob, miss_prob_small)``); its pixels become 0.
2. **class confusion**: each kept instance's class is replaced by a confusable one
   (:data:`CONFUSABLE`) with probability ``class_confusion`` times the table's weight.
3. **erosion**: every mask loses the pixels within ``mask_erosion_px`` of a pixel outside it
   (the image border does not count: the object goes on beyond it); freed pixels become 0.
4. **bleed**: every mask grows by ``mask_bleed_px`` (Euclidean disk) into neighbouring pixels
   that are background (0) or belong to an instance of lower priority. Priority goes with the
   instance's median clean depth: the nearer instance occludes, so it bleeds over the farther one
   and not the other way round (ties: the lower id wins).
5. **spurious instances**: ``Poisson(spurious_per_image)`` ellipses of a random object class are
   placed on pixels that no instance holds (centred on one such pixel); their ids follow the
   largest input id. Depth is left as is.
6. **scores**: every score is multiplied by ``U(1 - score_noise, 1)`` (oracle scores are 1, so
   scores are drawn in ``[1 - score_noise, 1]``).
7. Boxes are recomputed from the new masks (:func:`~meshtwin.perception.base.boxes_from_masks`);
   instances whose masks became empty are dropped.
8. **renumbering** (always, whatever the config): the kept instances get the ids ``1..n`` in an
   order drawn from their own random stream, as a real segmenter numbers the instances of each
   image independently. The ids of the ground truth never reach the output, so nothing
   downstream can associate instances across frames (or with the truth) by id: that has to be
   done from the masks and depth (:mod:`meshtwin.sitetwin.associate`).

Depth effects (on the depth image, independently of the masks):

1. Unknown depth (sky: inf, NaN or <= 0) is set to ``sky_depth_m``, as mono networks return a
   far depth there.
2. **edge blur**: Gaussian blur of log-depth with std ``edge_blur_px`` over all pixels (flying
   pixels at edges, sky included). Pixels whose blurred depth is beyond ``sky_cutoff_m`` are sky
   in the output; without blur the sky is the input's unknown pixels.
3. **low-frequency field**: depth times ``exp(lowfreq_rel * f)``, ``f`` a smooth random field of
   zero mean and unit std over the image (Gaussian-correlated, std ``lowfreq_scale_px``).
4. **iid noise**: depth times ``exp(depth_noise_rel * n)``, ``n`` standard normal per pixel.
5. **global scale and shift**: depth times ``exp(s)`` plus ``t``, ``s ~ N(0, depth_scale_std)``
   and ``t ~ N(0, depth_shift_std_m)``, one draw per image; then clipped to at least
   :data:`MIN_DEPTH_M`.
6. Sky pixels are set to inf. The result is float32, never NaN.

With every effect off (the ``clean`` preset) depth and masks are returned unchanged, up to the
renumbering of the instances.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from meshtwin.classes import CLASSES
from meshtwin.perception.base import Instance, PerceptionError, PerceptionResult, boxes_from_masks
from meshtwin.perception.oracle import oracle_perception

__all__ = [
    "CONFUSABLE",
    "MIN_DEPTH_M",
    "PRESETS",
    "NoiseConfig",
    "degrade",
    "noisy_perception",
    "preset",
]

#: Smallest depth [m] a degraded (finite) pixel may take, after the global shift.
MIN_DEPTH_M = 0.01

#: Confusable classes: class -> ((other class, weight), ...). An instance of class c is
#: relabelled with probability ``class_confusion * sum(weights of c)``, the new class drawn with
#: probability proportional to its weight. Pairs: car<->van, van<->truck, truck<->bus,
#: pole<->sign, person<->pole, and tree<->building at a fifth of the rate (rare). Classes not in
#: the table are never confused.
CONFUSABLE: Mapping[str, tuple[tuple[str, float], ...]] = MappingProxyType(
    {
        "car": (("van", 1.0),),
        "van": (("car", 0.5), ("truck", 0.5)),
        "truck": (("van", 0.5), ("bus", 0.5)),
        "bus": (("truck", 1.0),),
        "pole": (("sign", 0.5), ("person", 0.5)),
        "sign": (("pole", 1.0),),
        "person": (("pole", 1.0),),
        "tree": (("building", 0.2),),
        "building": (("tree", 0.2),),
    }
)

#: Classes a spurious instance may get (every object class).
_OBJECT_CLASSES: tuple[str, ...] = tuple(c for c in CLASSES if c not in ("none", "ground"))

# One random stream per effect (second word of the seed), so effects do not share draws.
_STREAM_MISS, _STREAM_CONFUSION, _STREAM_SPURIOUS, _STREAM_SCORE = 1, 2, 3, 4
_STREAM_LOWFREQ, _STREAM_IID, _STREAM_GLOBAL = 5, 6, 7
_STREAM_RENUMBER = 8


@dataclasses.dataclass(frozen=True)
class NoiseConfig:
    """How to degrade a perfect perception result. Every effect is off when its value is 0.

    Attributes
    ----------
    depth_scale_std : float
        Global multiplicative depth error: std of the log of the scale factor, one draw per image
        (0.05 is about 5 %).
    depth_shift_std_m : float
        Global additive depth error: std [m] of a shift added to every finite pixel.
    depth_noise_rel : float
        Per-pixel iid relative depth noise: std of the log-depth error (0.01 is about 1 %).
    lowfreq_rel : float
        Smooth multiplicative depth error: std of the log of a smooth field over the image.
    lowfreq_scale_px : float
        Correlation length [px] of that field (std of its Gaussian correlation), > 0.
    edge_blur_px : float
        Std [px] of a Gaussian blur of log-depth over all pixels (flying pixels at edges).
    sky_depth_m : float
        Depth [m] given to sky (unknown) pixels before the blur, as mono networks output there.
    sky_cutoff_m : float
        After the blur, pixels deeper than this [m] are sky (inf); 0 < cutoff < ``sky_depth_m``.
    mask_bleed_px : float
        Radius [px] by which each mask grows into background or lower-priority instances.
    mask_erosion_px : float
        Radius [px] by which each mask shrinks (an emptied instance is dropped).
    miss_prob : float
        Probability in [0, 1] that an instance is dropped entirely.
    miss_prob_small : float
        Probability in [0, 1] that a small instance is dropped (the larger of the two applies).
    small_px : int
        Instances with fewer pixels than this [px] count as small.
    spurious_per_image : float
        Poisson mean of spurious instances (random ellipses on unsegmented pixels) per image.
    spurious_min_axis_px, spurious_max_axis_px : float
        Range [px] of the ellipses' semi-axes (drawn uniformly), 1 <= min <= max.
    class_confusion : float
        Probability in [0, 1] (times the weights of :data:`CONFUSABLE`) that an instance's class
        is replaced by a confusable one.
    score_noise : float
        Scores are multiplied by a factor drawn uniformly in [1 - score_noise, 1]; in [0, 1].
    """

    depth_scale_std: float = 0.0
    depth_shift_std_m: float = 0.0
    depth_noise_rel: float = 0.0
    lowfreq_rel: float = 0.0
    lowfreq_scale_px: float = 80.0
    edge_blur_px: float = 0.0
    sky_depth_m: float = 300.0
    sky_cutoff_m: float = 250.0
    mask_bleed_px: float = 0.0
    mask_erosion_px: float = 0.0
    miss_prob: float = 0.0
    miss_prob_small: float = 0.0
    small_px: int = 200
    spurious_per_image: float = 0.0
    spurious_min_axis_px: float = 3.0
    spurious_max_axis_px: float = 20.0
    class_confusion: float = 0.0
    score_noise: float = 0.0

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                raise PerceptionError(f"NoiseConfig.{field.name} must be a number, got {value!r}")
            if not math.isfinite(float(value)) or float(value) < 0.0:
                raise PerceptionError(
                    f"NoiseConfig.{field.name} must be finite and >= 0, got {value!r}"
                )
        for name in ("miss_prob", "miss_prob_small", "class_confusion", "score_noise"):
            if getattr(self, name) > 1.0:
                raise PerceptionError(
                    f"NoiseConfig.{name} must lie in [0, 1], got {getattr(self, name)!r}"
                )
        if self.lowfreq_scale_px <= 0.0:
            raise PerceptionError(
                f"NoiseConfig.lowfreq_scale_px must be > 0, got {self.lowfreq_scale_px!r}"
            )
        if not 0.0 < self.sky_cutoff_m < self.sky_depth_m:
            raise PerceptionError(
                f"NoiseConfig.sky_cutoff_m must lie in (0, sky_depth_m = {self.sky_depth_m}), "
                f"got {self.sky_cutoff_m!r}"
            )
        if int(self.small_px) != self.small_px:
            raise PerceptionError(
                f"NoiseConfig.small_px must be a whole number of pixels, got {self.small_px!r}"
            )
        if self.spurious_min_axis_px < 1.0:
            raise PerceptionError(
                f"NoiseConfig.spurious_min_axis_px must be >= 1, got {self.spurious_min_axis_px!r}"
            )
        if self.spurious_max_axis_px < self.spurious_min_axis_px:
            raise PerceptionError(
                f"NoiseConfig.spurious_max_axis_px must be >= spurious_min_axis_px "
                f"({self.spurious_min_axis_px}), got {self.spurious_max_axis_px!r}"
            )

    @property
    def depth_effects(self) -> bool:
        """Whether any depth effect is on."""
        return any(
            v > 0
            for v in (
                self.depth_scale_std,
                self.depth_shift_std_m,
                self.depth_noise_rel,
                self.lowfreq_rel,
                self.edge_blur_px,
            )
        )


#: The named noise ladder. ``clean``: all off. ``mild`` (the notes' L1, a good current network):
#: 0.5 % iid depth noise, 1 px edge blur, 1 px mask bleed, 3 % global scale error, 5 % misses
#: (15 % for instances under 200 px), 0.2 spurious instances per image, 3 % class confusion,
#: scores in [0.8, 1]. ``harsh`` (the notes' L2 and beyond): 1.5 % iid, 1.75 px blur, 2 px bleed,
#: 3 % low-frequency field (80 px correlation), 10 % scale error, 0.5 m shift, 15 % misses (35 %
#: when small), 1 spurious instance per image, 10 % confusion, scores in [0.5, 1].
PRESETS: Mapping[str, NoiseConfig] = MappingProxyType(
    {
        "clean": NoiseConfig(),
        "mild": NoiseConfig(
            depth_scale_std=0.03,
            depth_noise_rel=0.005,
            edge_blur_px=1.0,
            mask_bleed_px=1.0,
            miss_prob=0.05,
            miss_prob_small=0.15,
            spurious_per_image=0.2,
            class_confusion=0.03,
            score_noise=0.2,
        ),
        "harsh": NoiseConfig(
            depth_scale_std=0.10,
            depth_shift_std_m=0.5,
            depth_noise_rel=0.015,
            lowfreq_rel=0.03,
            lowfreq_scale_px=80.0,
            edge_blur_px=1.75,
            mask_bleed_px=2.0,
            miss_prob=0.15,
            miss_prob_small=0.35,
            spurious_per_image=1.0,
            class_confusion=0.10,
            score_noise=0.5,
        ),
    }
)


def preset(name: str) -> NoiseConfig:
    """The :data:`PRESETS` entry ``name``; raises :class:`PerceptionError` listing the names."""
    try:
        return PRESETS[name]
    except (KeyError, TypeError):
        raise PerceptionError(
            f"unknown noise preset {name!r}; expected one of {', '.join(PRESETS)}"
        ) from None


def _resolve(config: NoiseConfig | str) -> tuple[NoiseConfig, str]:
    """(config, name): a preset name or a config; the name is the preset's or ``"custom"``."""
    if isinstance(config, str):
        return preset(config), config
    if not isinstance(config, NoiseConfig):
        raise PerceptionError(
            f"config must be a NoiseConfig or a preset name, got {type(config).__name__}"
        )
    for name, cfg in PRESETS.items():
        if cfg == config:
            return config, name
    return config, "custom"


def _rng(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng([seed, stream])


# --------------------------------------------------------------------------------------------
# Depth


def _lowfreq_field(shape: tuple[int, int], scale_px: float, rng: np.random.Generator) -> NDArray:
    """Smooth random field of zero mean and unit std, Gaussian-correlated over ``scale_px``."""
    h, w = shape
    step = max(1, int(scale_px // 4))  # filter on a coarse grid, 4+ cells per correlation length
    sigma = scale_px / step
    pad = math.ceil(3 * sigma)  # margin so the image sees no boundary effect of the filter
    coarse = rng.standard_normal((h // step + 2 + 2 * pad, w // step + 2 + 2 * pad))
    coarse = ndimage.gaussian_filter(coarse, sigma=sigma, mode="reflect")
    rows = (np.arange(h) + 0.5) / step + pad
    cols = (np.arange(w) + 0.5) / step + pad
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    field = ndimage.map_coordinates(coarse, [rr, cc], order=1, mode="nearest")
    field -= field.mean()
    std = field.std()
    return field / std if std > 0 else np.zeros(shape)


def _degrade_depth(depth: NDArray, config: NoiseConfig, seed: int) -> NDArray:
    """The depth effects, in the order of the module docstring."""
    unknown = ~(np.isfinite(depth) & (depth > 0))
    if not config.depth_effects:
        return np.where(unknown, np.float32(np.inf), depth).astype(np.float32)
    d = np.where(unknown, config.sky_depth_m, depth).astype(np.float64)
    sky = unknown
    if config.edge_blur_px > 0:
        log_d = ndimage.gaussian_filter(np.log(d), sigma=config.edge_blur_px, mode="nearest")
        d = np.exp(log_d)
        sky = d > config.sky_cutoff_m
    if config.lowfreq_rel > 0:
        field = _lowfreq_field(d.shape, config.lowfreq_scale_px, _rng(seed, _STREAM_LOWFREQ))
        d *= np.exp(config.lowfreq_rel * field)
    if config.depth_noise_rel > 0:
        noise = _rng(seed, _STREAM_IID).standard_normal(d.shape)
        d *= np.exp(config.depth_noise_rel * noise)
    if config.depth_scale_std > 0 or config.depth_shift_std_m > 0:
        g = _rng(seed, _STREAM_GLOBAL)
        scale, shift = g.standard_normal(2)
        d = d * math.exp(config.depth_scale_std * scale) + config.depth_shift_std_m * shift
        d = np.maximum(d, MIN_DEPTH_M)
    d[sky] = np.inf
    return d.astype(np.float32)


# --------------------------------------------------------------------------------------------
# Masks


def _window(slc: tuple[slice, slice], pad: int, shape: tuple[int, int]) -> tuple[slice, slice]:
    return tuple(
        slice(max(0, s.start - pad), min(n, s.stop + pad)) for s, n in zip(slc, shape, strict=True)
    )


def _erode(labels: NDArray, radius: float) -> NDArray:
    """Every mask minus its pixels within ``radius`` of a pixel outside it (not the border)."""
    out = labels.copy()
    pad = math.ceil(radius) + 1
    for k, slc in enumerate(ndimage.find_objects(labels), start=1):
        if slc is None:
            continue
        win = _window(slc, pad, labels.shape)
        mask = labels[win] == k
        if mask.all():  # nothing but the object within reach (it fills the image)
            continue
        inside = ndimage.distance_transform_edt(mask)
        out[win][mask & (inside <= radius)] = 0
    return out


def _bleed(labels: NDArray, radius: float, priority: dict[int, float]) -> NDArray:
    """Grow each mask by ``radius`` into background and lower-priority instances."""
    ids = sorted(priority, key=lambda k: priority[k])  # ascending priority
    rank = np.full(int(labels.max()) + 1, -1, dtype=np.int64)  # background: -1
    for r, k in enumerate(ids):
        rank[k] = r
    pixel_rank = rank[labels]
    out = labels.copy()
    pad = math.ceil(radius)
    slices = ndimage.find_objects(labels)
    for r, k in enumerate(ids):
        slc = slices[k - 1]
        win = _window(slc, pad, labels.shape)
        mask = labels[win] == k
        grown = ndimage.distance_transform_edt(~mask) <= radius
        # Higher-priority instances come later and overwrite; nothing overwrites a pixel of a
        # higher-priority instance.
        out[win][grown & (pixel_rank[win] < r)] = k
    return out


def _priorities(labels: NDArray, depth: NDArray) -> dict[int, float]:
    """Bleed priority of each id present: nearer (smaller median depth) first, ties lower id."""
    ids = np.unique(labels[labels > 0])
    if ids.size == 0:
        return {}
    finite = np.where(np.isfinite(depth) & (depth > 0), depth, np.inf)
    medians = np.atleast_1d(ndimage.median(finite, labels, ids))
    order = sorted(zip(ids.tolist(), medians.tolist(), strict=True), key=lambda t: (-t[1], -t[0]))
    return {k: float(r) for r, (k, _) in enumerate(order)}


def _ellipse(
    shape: tuple[int, int], centre: tuple[int, int], axes: tuple[float, float], angle: float
) -> tuple[tuple[slice, slice], NDArray]:
    """(window, mask): pixels whose centres lie in an ellipse centred on pixel ``centre``."""
    i0, j0 = centre
    reach = math.ceil(max(axes))
    win = (
        slice(max(0, i0 - reach), min(shape[0], i0 + reach + 1)),
        slice(max(0, j0 - reach), min(shape[1], j0 + reach + 1)),
    )
    di = np.arange(win[0].start, win[0].stop)[:, None] - i0
    dj = np.arange(win[1].start, win[1].stop)[None, :] - j0
    c, s = math.cos(angle), math.sin(angle)
    x = c * dj + s * di
    y = -s * dj + c * di
    return win, (x / axes[0]) ** 2 + (y / axes[1]) ** 2 <= 1.0


# --------------------------------------------------------------------------------------------
# The backend


def degrade(result: PerceptionResult, config: NoiseConfig | str, seed: int) -> PerceptionResult:
    """Degrade a (perfect) perception result as configured.

    Parameters
    ----------
    result : PerceptionResult
        Usually the oracle's.
    config : NoiseConfig or str
        The effects, or the name of one of :data:`PRESETS`.
    seed : int
        Non-negative seed; the same seed gives the same output.

    Returns
    -------
    PerceptionResult
        Backend ``"noisy:<preset>"`` (``"noisy:custom"`` for a config that is no preset).
        Instances whose mask became empty are dropped, boxes match the new masks, and the kept
        instances (spurious ones included) are renumbered ``1..n`` in a random order drawn from
        ``seed`` (:func:`_renumber`): an output id says nothing about the input id, and the ids of
        two frames or two seeds are unrelated. Depth is float32 with inf for sky (and for any
        unknown input pixel), never NaN.
    """
    if not isinstance(result, PerceptionResult):
        raise PerceptionError(f"result must be a PerceptionResult, got {type(result).__name__}")
    cfg, name = _resolve(config)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise PerceptionError(f"seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)

    labels = result.instance_id
    instances = {i.instance_id: i for i in result.instances}
    max_id = max(instances, default=0)
    sizes = np.bincount(labels.ravel(), minlength=max_id + 1)
    changed = False  # whether the id image changed (then boxes are recomputed)

    # 1. misses
    if cfg.miss_prob > 0 or cfg.miss_prob_small > 0:
        rng = _rng(seed, _STREAM_MISS)
        small_prob = max(cfg.miss_prob, cfg.miss_prob_small)
        dropped = []
        for k in sorted(instances):
            p = small_prob if sizes[k] < cfg.small_px else cfg.miss_prob
            if rng.random() < p:
                dropped.append(k)
        for k in dropped:
            del instances[k]
        if dropped:
            labels = np.where(np.isin(labels, dropped), 0, labels).astype(np.int32)
            changed = True

    # 2. class confusion
    if cfg.class_confusion > 0:
        rng = _rng(seed, _STREAM_CONFUSION)
        for k in sorted(instances):
            inst = instances[k]
            u = rng.random()
            options = CONFUSABLE.get(inst.class_name, ())
            weights = np.array([w for _, w in options])
            if options and u < cfg.class_confusion * weights.sum():
                pick = int(np.searchsorted(np.cumsum(weights) * cfg.class_confusion, u, "right"))
                new = options[min(pick, len(options) - 1)][0]
                instances[k] = dataclasses.replace(inst, class_name=new)

    # 3. erosion, 4. bleed
    if cfg.mask_erosion_px > 0 and labels.any():
        labels = _erode(labels, cfg.mask_erosion_px)
        changed = True
    if cfg.mask_bleed_px > 0 and labels.any():
        labels = _bleed(labels, cfg.mask_bleed_px, _priorities(labels, result.depth_m))
        changed = True

    # 5. spurious instances
    if cfg.spurious_per_image > 0:
        rng = _rng(seed, _STREAM_SPURIOUS)
        count = int(rng.poisson(cfg.spurious_per_image))
        for n in range(count):
            free = np.flatnonzero(labels == 0)
            if free.size == 0:
                break
            centre = np.unravel_index(free[rng.integers(free.size)], labels.shape)
            axes = rng.uniform(cfg.spurious_min_axis_px, cfg.spurious_max_axis_px, 2)
            angle = rng.uniform(0.0, math.pi)
            cls = _OBJECT_CLASSES[rng.integers(len(_OBJECT_CLASSES))]
            win, blob = _ellipse(labels.shape, centre, (axes[0], axes[1]), angle)
            k = max_id + 1 + n
            if labels is result.instance_id:
                labels = labels.copy()
            labels[win][blob & (labels[win] == 0)] = k
            instances[k] = Instance(k, cls, 1.0, (0.0, 0.0, 0.0, 0.0))
            changed = True

    # 6. scores
    if cfg.score_noise > 0:
        rng = _rng(seed, _STREAM_SCORE)
        for k in sorted(instances):
            factor = rng.uniform(1.0 - cfg.score_noise, 1.0)
            inst = instances[k]
            instances[k] = dataclasses.replace(inst, score=float(min(1.0, inst.score * factor)))

    # 7. boxes; drop instances emptied here (those empty in the input are kept as they were)
    if changed:
        boxes = boxes_from_masks(labels)
        kept = {}
        for k, inst in instances.items():
            if k in boxes:
                kept[k] = dataclasses.replace(inst, box_xyxy_px=boxes[k])
            elif k <= max_id and sizes[k] == 0:
                kept[k] = inst
        instances = kept

    depth = _degrade_depth(result.depth_m, cfg, seed)
    labels, renumbered = _renumber(labels, instances, _rng(seed, _STREAM_RENUMBER))
    return PerceptionResult(depth, labels, renumbered, result.depth_kind, f"noisy:{name}")


def _renumber(
    labels: NDArray, instances: Mapping[int, Instance], rng: np.random.Generator
) -> tuple[NDArray, tuple[Instance, ...]]:
    """The instances renumbered ``1..n`` in a random order, as a segmenter numbers them.

    Parameters
    ----------
    labels : ndarray of int, shape (H, W)
        Instance id of each pixel (0: none); every nonzero id is a key of ``instances``.
    instances : mapping of int to Instance
        The kept instances by their current id (n of them; some may hold no pixel).
    rng : numpy.random.Generator
        The renumbering stream: the instance of the k-th smallest current id gets the id
        ``1 + permutation[k]``.

    Returns
    -------
    labels : ndarray, shape (H, W), int32
        The new id of each pixel (0 stays 0).
    instances : tuple of Instance
        The instances with their new ids, sorted by new id.
    """
    old = sorted(instances)
    lut = np.zeros(max([0, *old, int(labels.max(initial=0))]) + 1, dtype=np.int32)
    new_ids = rng.permutation(len(old)) + 1
    lut[old] = new_ids
    out = {
        int(n): dataclasses.replace(instances[k], instance_id=int(n))
        for k, n in zip(old, new_ids, strict=True)
    }
    return lut[labels].astype(np.int32), tuple(out[n] for n in sorted(out))


def noisy_perception(
    sidecar_dir: str | Path,
    config_or_preset_name: NoiseConfig | str,
    seed: int,
    image_shape: tuple[int, int] | None = None,
) -> PerceptionResult:
    """The oracle of a synthetic sample (:func:`oracle_perception`), then :func:`degrade`.

    Parameters
    ----------
    sidecar_dir : path-like
        ``ground_truth/sample_<i>`` folder.
    config_or_preset_name : NoiseConfig or str
        The effects, or a name of :data:`PRESETS` (``clean``, ``mild``, ``harsh``).
    seed : int
        Non-negative seed.
    image_shape : (H, W), optional
        Expected image size; a mismatch raises :class:`PerceptionError`.
    """
    _resolve(config_or_preset_name)  # fail on a bad name before reading files
    return degrade(oracle_perception(sidecar_dir, image_shape), config_or_preset_name, seed)
