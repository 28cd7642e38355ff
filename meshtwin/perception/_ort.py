"""The onnxruntime adapter: the only module of meshtwin that imports :mod:`onnxruntime`.

It loads a user-supplied ``.onnx`` file into an :class:`OrtModel` (input and output names,
shapes, element types and the model's ``custom_metadata_map``) and runs it on NumPy feeds. Every
failure becomes a :class:`~meshtwin.perception.base.PerceptionError` whose message starts with the
model file's name and says what was expected and what was found; no onnxruntime traceback reaches
the caller. Sessions use the CPU execution provider only. onnxruntime is imported on first use.

Shapes are tuples whose entries are an ``int`` (static dimension), a ``str`` (a named dynamic
dimension, e.g. ``"batch"``) or ``None`` (an unnamed dynamic dimension).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from meshtwin.perception.base import PerceptionError

__all__ = [
    "OrtModel",
    "TensorInfo",
    "format_shape",
    "is_static",
    "load_session",
    "run",
]

#: ONNX element type strings reported by onnxruntime -> NumPy dtypes.
_ONNX_DTYPES: Mapping[str, np.dtype] = MappingProxyType(
    {
        "tensor(float)": np.dtype(np.float32),
        "tensor(float16)": np.dtype(np.float16),
        "tensor(double)": np.dtype(np.float64),
        "tensor(int64)": np.dtype(np.int64),
        "tensor(int32)": np.dtype(np.int32),
        "tensor(int8)": np.dtype(np.int8),
        "tensor(uint8)": np.dtype(np.uint8),
        "tensor(bool)": np.dtype(np.bool_),
    }
)

Shape = tuple[int | str | None, ...]


def _onnxruntime():
    """Import onnxruntime, or raise a PerceptionError saying how to install it."""
    try:
        import onnxruntime
    except ImportError as err:  # pragma: no cover - onnxruntime is a dependency of meshtwin
        raise PerceptionError(
            f"the onnx perception backend needs onnxruntime (pip install onnxruntime): {err}"
        ) from None
    return onnxruntime


def format_shape(shape: Shape) -> str:
    """Shape as text, e.g. ``(1, 3, H, W)``; unnamed dynamic dimensions print as ``?``."""
    parts = ["?" if d is None else str(d) for d in shape]
    return "(" + ", ".join(parts) + (",)" if len(parts) == 1 else ")")


def is_static(dim: int | str | None) -> bool:
    """True for a fixed (integer) dimension, False for a dynamic one."""
    return isinstance(dim, int) and not isinstance(dim, bool)


@dataclasses.dataclass(frozen=True)
class TensorInfo:
    """Name, shape and element type of one model input or output.

    Attributes
    ----------
    name : str
    shape : tuple of (int or str or None)
        Static dimensions as int, named dynamic ones as str, unnamed dynamic ones as None.
    onnx_type : str
        onnxruntime's element type string, e.g. ``"tensor(float)"``.
    """

    name: str
    shape: Shape
    onnx_type: str

    @property
    def dtype(self) -> np.dtype | None:
        """NumPy dtype of the elements, None for a type meshtwin does not feed."""
        return _ONNX_DTYPES.get(self.onnx_type)

    def describe(self) -> str:
        """``'name' (1, 3, H, W)``, for error messages."""
        return f"{self.name!r} {format_shape(self.shape)}"


@dataclasses.dataclass(frozen=True)
class OrtModel:
    """A loaded ONNX model: its interface and the onnxruntime session behind it.

    Attributes
    ----------
    path : Path
        The model file.
    what : str
        The role of the model, used in messages (e.g. ``"YOLO detector"``).
    inputs, outputs : tuple of TensorInfo
        In the model's order.
    metadata : Mapping[str, str]
        The model's ``custom_metadata_map`` (Ultralytics writes ``names``, ``imgsz``, ``task``...).
    """

    path: Path
    what: str
    inputs: tuple[TensorInfo, ...]
    outputs: tuple[TensorInfo, ...]
    metadata: Mapping[str, str]
    session: Any = dataclasses.field(repr=False, compare=False)

    @property
    def label(self) -> str:
        """The model file's name, which starts every error message about it."""
        return self.path.name

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.inputs)

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.outputs)

    def input(self, name: str) -> TensorInfo | None:
        """The input called ``name``, or None."""
        return next((t for t in self.inputs if t.name == name), None)

    def output(self, name: str) -> TensorInfo | None:
        """The output called ``name``, or None."""
        return next((t for t in self.outputs if t.name == name), None)

    def describe_inputs(self) -> str:
        """All inputs as text: ``'images' (1, 3, 640, 640), ...``."""
        return ", ".join(t.describe() for t in self.inputs) or "no inputs"

    def describe_outputs(self) -> str:
        """All outputs as text: ``'output0' (1, 84, 8400), ...``."""
        return ", ".join(t.describe() for t in self.outputs) or "no outputs"


def _first_line(err: BaseException) -> str:
    text = str(err).strip() or type(err).__name__
    return text.splitlines()[0][:300]


def _tensor_info(node_arg) -> TensorInfo:
    shape = node_arg.shape
    dims: list[int | str | None] = []
    for d in shape if shape is not None else ():
        if isinstance(d, int) and d >= 0:
            dims.append(int(d))
        elif isinstance(d, str) and d:
            dims.append(d)
        else:
            dims.append(None)
    return TensorInfo(str(node_arg.name), tuple(dims), str(node_arg.type))


def load_session(path: str | Path, what: str) -> OrtModel:
    """Load an ONNX model file on the CPU.

    Parameters
    ----------
    path : path-like
        The ``.onnx`` file (external-data files next to it are found by onnxruntime).
    what : str
        The role of the model, for messages (``"depth model"``, ``"SAM decoder"``...).

    Returns
    -------
    OrtModel

    Raises
    ------
    PerceptionError
        If the file does not exist, is not a file, or onnxruntime cannot load it.
    """
    p = Path(path)
    if not p.exists():
        raise PerceptionError(f"{p.name}: {what} file not found: {str(p)!r} does not exist")
    if not p.is_file():
        raise PerceptionError(f"{p.name}: {what} model path {str(p)!r} is not a file")
    ort = _onnxruntime()
    options = ort.SessionOptions()
    options.log_severity_level = 3  # errors only: warnings would go to stderr, not Python
    try:
        session = ort.InferenceSession(
            str(p), sess_options=options, providers=["CPUExecutionProvider"]
        )
    except Exception as err:  # onnxruntime raises its own exception classes
        raise PerceptionError(
            f"{p.name}: cannot load the {what} as an ONNX model: {_first_line(err)}"
        ) from None
    meta = session.get_modelmeta()
    metadata = MappingProxyType(dict(meta.custom_metadata_map or {}))
    return OrtModel(
        path=p,
        what=what,
        inputs=tuple(_tensor_info(a) for a in session.get_inputs()),
        outputs=tuple(_tensor_info(a) for a in session.get_outputs()),
        metadata=metadata,
        session=session,
    )


def _check_feed(model: OrtModel, spec: TensorInfo, value: NDArray) -> NDArray:
    arr = np.asarray(value)
    if len(spec.shape) != arr.ndim or any(
        is_static(d) and d != n for d, n in zip(spec.shape, arr.shape, strict=False)
    ):
        raise PerceptionError(
            f"{model.label}: input {spec.name!r} expects shape {format_shape(spec.shape)}, "
            f"got {format_shape(arr.shape)}"
        )
    dtype = spec.dtype
    if dtype is None:
        raise PerceptionError(
            f"{model.label}: input {spec.name!r} has element type {spec.onnx_type}, which "
            f"meshtwin does not feed (expected one of {', '.join(_ONNX_DTYPES)})"
        )
    if arr.dtype != dtype:
        numeric = (np.issubdtype(arr.dtype, np.number) or arr.dtype == np.bool_) and (
            np.issubdtype(dtype, np.number) or dtype == np.bool_
        )
        if not numeric:
            raise PerceptionError(
                f"{model.label}: input {spec.name!r} expects {spec.onnx_type}, got {arr.dtype}"
            )
        arr = arr.astype(dtype)
    return np.ascontiguousarray(arr)


def run(
    model: OrtModel, feeds: Mapping[str, NDArray], outputs: tuple[str, ...] | None = None
) -> dict[str, NDArray]:
    """Run a model once.

    Parameters
    ----------
    model : OrtModel
    feeds : mapping str -> ndarray
        One array per model input, named as the model names them. Numeric arrays are cast to the
        input's element type; shapes must match the static dimensions.
    outputs : tuple of str, optional
        Outputs to compute; all of them by default.

    Returns
    -------
    dict str -> ndarray
        The requested outputs by name.

    Raises
    ------
    PerceptionError
        If a feed is missing, unknown or has the wrong rank or a wrong static dimension, or if
        onnxruntime fails (its message's first line is quoted).
    """
    expected = set(model.input_names)
    given = set(feeds)
    if given != expected:
        missing, unknown = sorted(expected - given), sorted(given - expected)
        raise PerceptionError(
            f"{model.label}: the {model.what} takes inputs {model.describe_inputs()}; "
            f"missing {missing}, unknown {unknown}"
        )
    names = tuple(outputs) if outputs is not None else model.output_names
    absent = [n for n in names if n not in model.output_names]
    if absent:
        raise PerceptionError(
            f"{model.label}: no outputs named {absent}; the model has {model.describe_outputs()}"
        )
    prepared = {spec.name: _check_feed(model, spec, feeds[spec.name]) for spec in model.inputs}
    try:
        values = model.session.run(list(names), prepared)
    except Exception as err:  # onnxruntime raises its own exception classes
        raise PerceptionError(
            f"{model.label}: the {model.what} failed to run: {_first_line(err)}"
        ) from None
    return {n: np.asarray(v) for n, v in zip(names, values, strict=True)}
