"""Semantic segmentation models (:class:`SemanticModel`): per-pixel class logits in ONNX.

Any Cityscapes, ADE20K... model gives the classes that COCO lacks; its class names are mapped to
meshtwin classes by :mod:`meshtwin.perception.rules`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.constants import IMAGENET_MEAN, IMAGENET_STD
from meshtwin.perception._ort import OrtModel, format_shape, load_session, run
from meshtwin.perception.base import PerceptionError
from meshtwin.perception.onnx._common import (
    _check_image,
    _dim_ok,
    _image_input_hw,
    parse_class_names,
    resize_bilinear,
)
from meshtwin.perception.onnx.depth import depth_preprocess

__all__ = ["SEMANTIC_EXTRA_CLASSES", "SemanticModel", "SemanticPrediction"]

#: Classes that a semantic model adds next to a COCO detector (COCO lacks or misses them).
SEMANTIC_EXTRA_CLASSES: tuple[str, ...] = ("building", "tree", "pole", "sign")


@dataclasses.dataclass(frozen=True)
class SemanticPrediction:
    """Output of :meth:`SemanticModel.predict`.

    Attributes
    ----------
    labels : ndarray, shape (H, W), int32
        Index into the model's class names per pixel.
    score : ndarray, shape (H, W), float32
        Softmax probability of that label, in [0, 1].
    """

    labels: NDArray
    score: NDArray


class SemanticModel:
    """A semantic segmentation model in ONNX: per-pixel class logits (1, C, h, w).

    Parameters
    ----------
    path : path-like
        One input (1, 3, h, w) of normalised RGB; the first output (1, C, h, w) of logits.
    class_names : sequence of str, optional
        The C class names; default the model's ``names`` metadata (dict or list literal).
        They are mapped to meshtwin classes by
        :data:`meshtwin.perception.rules.SEMANTIC_TO_MESHTWIN`.
    mean, std : (float, float, float)
        Normalisation of RGB / 255 (ImageNet by default).
    input_size : (int, int), optional
        (h, w) [px] for a dynamic-size model (default: the image size).
    """

    def __init__(
        self,
        path: str | Path,
        class_names: Sequence[str] | None = None,
        *,
        mean: Sequence[float] = IMAGENET_MEAN,
        std: Sequence[float] = IMAGENET_STD,
        input_size: tuple[int, int] | None = None,
    ) -> None:
        m = load_session(path, "semantic model")
        self._model = m
        h, w = _image_input_hw(m)
        if input_size is not None:
            size = (int(input_size[0]), int(input_size[1]))
            if h is not None and w is not None and size != (h, w):
                raise PerceptionError(
                    f"{m.label}: input_size {size} differs from the model's static input "
                    f"{m.describe_inputs()}"
                )
            h, w = size
        self.input_size = (h, w) if h is not None and w is not None else None
        self.mean, self.std = tuple(mean), tuple(std)
        if class_names is not None:
            names = tuple(str(n) for n in class_names)
        elif "names" in m.metadata:
            names = parse_class_names(m.metadata["names"], m.label)
        else:
            raise PerceptionError(
                f"{m.label}: the semantic model has no 'names' metadata; pass class_names"
            )
        self.class_names: tuple[str, ...] = names
        out = m.outputs[0] if m.outputs else None
        if out is None or (
            out.shape
            and (
                len(out.shape) != 4
                or not _dim_ok(out.shape[0], 1)
                or not _dim_ok(out.shape[1], len(names))
            )
        ):
            got = m.describe_outputs()
            raise PerceptionError(
                f"{m.label}: expected an output of shape (1, {len(names)}, h, w) "
                f"({len(names)} class names), got {got}"
            )

    @property
    def model(self) -> OrtModel:
        """The loaded model (names, shapes, metadata)."""
        return self._model

    def predict(self, image: ArrayLike) -> SemanticPrediction:
        """Per-pixel labels of one image (logits resized bilinearly to the image, then argmax).

        Parameters
        ----------
        image : array_like, shape (H, W, 3), uint8

        Returns
        -------
        SemanticPrediction
        """
        img = _check_image(image)
        size = self.input_size or img.shape[:2]
        x = depth_preprocess(img, size, self.mean, self.std)
        out = self._model.outputs[0].name
        logits = run(self._model, {self._model.inputs[0].name: x}, (out,))[out]
        c = len(self.class_names)
        if logits.ndim != 4 or logits.shape[:2] != (1, c):
            raise PerceptionError(
                f"{self._model.label}: expected output {out!r} of shape (1, {c}, h, w), "
                f"got {format_shape(logits.shape)}"
            )
        z = resize_bilinear(logits[0].astype(np.float32), img.shape[:2], axes=(1, 2))
        labels = np.argmax(z, axis=0).astype(np.int32)
        zmax = np.take_along_axis(z, labels[None], axis=0)[0]
        score = 1.0 / np.sum(np.exp(z - zmax[None]), axis=0)
        return SemanticPrediction(labels, score.astype(np.float32))
