"""Weight-free ONNX graphs and synthetic scenes for the onnx-backend tests.

The graphs have the real input/output names and shapes of the models they stand in for, but no
weights: :func:`constant_model` outputs tensors crafted by the test (each output is
``constant + 0 * sum(inputs)`` so that every input is used), :func:`channel_mean_model` is a
one-node ReduceMean. :func:`raycast` renders range depth of boxes, vertical cylinders and spheres
on the z = 0 ground for a :class:`~meshtwin.camera.Camera`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from meshtwin.camera import Camera, CameraIntrinsics, CameraPose, pixel_centres, pixel_to_ray

OPSET = 17
IR_VERSION = 8

_TYPES = {np.dtype(np.float32): TensorProto.FLOAT, np.dtype(np.int64): TensorProto.INT64}


def _value_info(name: str, shape: Sequence[int | str | None], dtype=np.float32):
    return helper.make_tensor_value_info(name, _TYPES[np.dtype(dtype)], list(shape))


def save_model(
    path: Path,
    nodes: list,
    inputs: list,
    outputs: list,
    initializers: Sequence = (),
    metadata: Mapping[str, str] | None = None,
) -> Path:
    """Check and write a model built from nodes and value infos; returns ``path``."""
    graph = helper.make_graph(nodes, "stub", inputs, outputs, initializer=list(initializers))
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)])
    model.ir_version = IR_VERSION
    if metadata:
        helper.set_model_props(model, {str(k): str(v) for k, v in metadata.items()})
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return Path(path)


def constant_model(
    path: Path,
    inputs: Mapping[str, Sequence[int | str | None]],
    outputs: Mapping[str, np.ndarray],
    metadata: Mapping[str, str] | None = None,
) -> Path:
    """A graph whose outputs are the given arrays, whatever the (float32) inputs.

    Parameters
    ----------
    path : Path
        Where to write the ``.onnx`` file.
    inputs : mapping name -> shape
        Graph inputs (float32); dims may be str (named dynamic) or None.
    outputs : mapping name -> ndarray
        Graph outputs (float32), in order.
    metadata : mapping, optional
        ``metadata_props`` (e.g. ``{"names": "{0: 'person'}"}``).
    """
    nodes, inits = [], []
    sums = []
    for k, name in enumerate(inputs):
        nodes.append(helper.make_node("ReduceSum", [name], [f"sum{k}"], keepdims=0))
        sums.append(f"sum{k}")
    total = sums[0]
    for k, s in enumerate(sums[1:]):
        nodes.append(helper.make_node("Add", [total, s], [f"acc{k}"]))
        total = f"acc{k}"
    inits.append(numpy_helper.from_array(np.array(0.0, dtype=np.float32), "zero"))
    nodes.append(helper.make_node("Mul", [total, "zero"], ["nothing"]))
    outs = []
    for k, (name, value) in enumerate(outputs.items()):
        arr = np.asarray(value, dtype=np.float32)
        inits.append(numpy_helper.from_array(arr, f"const{k}"))
        nodes.append(helper.make_node("Add", [f"const{k}", "nothing"], [name]))
        outs.append(_value_info(name, arr.shape))
    ins = [_value_info(n, s) for n, s in inputs.items()]
    return save_model(path, nodes, ins, outs, inits, metadata)


def channel_mean_model(
    path: Path,
    input_name: str = "image",
    input_shape: Sequence[int | str | None] = (1, 3, "height", "width"),
    output_name: str = "depth",
) -> Path:
    """Depth-Anything-like stub: ``depth = mean over channels of the input``, (1, h, w)."""
    node = helper.make_node("ReduceMean", [input_name], [output_name], axes=[1], keepdims=0)
    out_shape = [input_shape[0], input_shape[2], input_shape[3]]
    return save_model(
        path, [node], [_value_info(input_name, input_shape)], [_value_info(output_name, out_shape)]
    )


# --- Segment Anything and semantic stubs --------------------------------------------------------

#: Inputs of the official SAM v1 ONNX decoder (``scripts/export_onnx_model.py``).
SAM_DECODER_INPUTS: dict[str, tuple] = {
    "image_embeddings": (1, 256, 64, 64),
    "point_coords": (1, "num_points", 2),
    "point_labels": (1, "num_points"),
    "mask_input": (1, 1, 256, 256),
    "has_mask_input": (1,),
    "orig_im_size": (2,),
}


def sam_encoder_model(path: Path, inputs: Mapping[str, Sequence] | None = None) -> Path:
    """SAM encoder stub: ``input_image`` (1, 3, 1024, 1024) -> zero ``image_embeddings``."""
    inputs = inputs or {"input_image": (1, 3, 1024, 1024)}
    return constant_model(path, inputs, {"image_embeddings": np.zeros((1, 256, 64, 64))})


def sam_decoder_model(
    path: Path,
    low_res_logits: np.ndarray,
    inputs: Mapping[str, Sequence] = SAM_DECODER_INPUTS,
    low_name: str = "low_res_masks",
) -> Path:
    """SAM decoder stub returning ``low_res_logits`` (256, 256) as ``low_res_masks``.

    Its ``masks`` output is deliberately all zeros: the backend must not use it.
    """
    outputs = {
        "masks": np.zeros((1, 1, 8, 8)),
        "iou_predictions": np.ones((1, 1)),
        low_name: np.asarray(low_res_logits)[None, None],
    }
    return constant_model(path, inputs, outputs)


#: The 19 Cityscapes training class names.
CITYSCAPES_NAMES: tuple[str, ...] = (
    "road",
    "sidewalk",
    "building",
    "wall",
    "fence",
    "pole",
    "traffic light",
    "traffic sign",
    "vegetation",
    "terrain",
    "sky",
    "person",
    "rider",
    "car",
    "truck",
    "bus",
    "train",
    "motorcycle",
    "bicycle",
)


# --- YOLO outputs -------------------------------------------------------------------------------


def yolo_output0(
    boxes_cxcywh: Sequence[Sequence[float]],
    classes: Sequence[int],
    scores: Sequence[float],
    num_classes: int = 80,
    num_anchors: int = 84,
    coeffs: Sequence[Sequence[float]] | None = None,
    first_anchor: int = 3,
) -> np.ndarray:
    """A channel-first ``output0`` (1, 4 + nc + nm, N) with the given detections.

    Detection k goes to anchor ``first_anchor + 5 k``; other anchors have zero scores.
    """
    nm = 0 if coeffs is None else len(coeffs[0])
    out = np.zeros((1, 4 + num_classes + nm, num_anchors), dtype=np.float32)
    out[0, 2:4] = 1.0  # tiny boxes at the origin for the empty anchors
    for k, (box, c, s) in enumerate(zip(boxes_cxcywh, classes, scores, strict=True)):
        a = first_anchor + 5 * k
        out[0, :4, a] = box
        out[0, 4 + c, a] = s
        if coeffs is not None:
            out[0, 4 + num_classes :, a] = coeffs[k]
    return out


def yolo_protos(rects: Sequence[tuple[int, int, int, int]], size: int = 16) -> np.ndarray:
    """Prototypes (1, 32, size, size): prototype k is +10 on cells ``rects[k]`` (r0, r1, c0, c1)
    and -10 elsewhere; the remaining prototypes are a constant 3 (ignored by unit coefficients).
    """
    protos = np.full((1, 32, size, size), 3.0, dtype=np.float32)
    for k, (r0, r1, c0, c1) in enumerate(rects):
        protos[0, k] = -10.0
        protos[0, k, r0:r1, c0:c1] = 10.0
    return protos


def unit_coeffs(k: int, nm: int = 32) -> np.ndarray:
    """Mask coefficients selecting prototype k."""
    c = np.zeros(nm, dtype=np.float32)
    c[k] = 1.0
    return c


def to_letterbox_cxcywh(box_xyxy, gain: float, pad: tuple[int, int]) -> list[float]:
    """An image-pixel box (x1, y1, x2, y2) as letterboxed (cx, cy, w, h)."""
    x1, y1, x2, y2 = box_xyxy
    lx1, ly1 = x1 * gain + pad[0], y1 * gain + pad[1]
    lx2, ly2 = x2 * gain + pad[0], y2 * gain + pad[1]
    return [(lx1 + lx2) / 2, (ly1 + ly2) / 2, lx2 - lx1, ly2 - ly1]


# --- Synthetic scenes ---------------------------------------------------------------------------


def street_camera(
    width_px: int, height_px: int, height_m: float = 6.0, tilt_deg: float = 10.0
) -> Camera:
    """A 110-degree camera ``height_m`` above the ground, facing east (+x), tilted down."""
    intr = CameraIntrinsics.from_fov(width_px, height_px, 110.0)
    return Camera(intr, CameraPose(np.array([0.0, 0.0, height_m]), 90.0, tilt_deg))


def _box_hits(o, d, lo, hi):
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (np.asarray(lo) - o) / d
        t2 = (np.asarray(hi) - o) / d
    tmin = np.nanmax(np.minimum(t1, t2), axis=-1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=-1)
    return np.where((tmax >= tmin) & (tmin > 0), tmin, np.inf)


def _cylinder_hits(o, d, centre_xy, radius, z0, z1):
    px, py = o[0] - centre_xy[0], o[1] - centre_xy[1]
    a = d[..., 0] ** 2 + d[..., 1] ** 2
    b = 2 * (px * d[..., 0] + py * d[..., 1])
    c = px**2 + py**2 - radius**2
    disc = b**2 - 4 * a * c
    with np.errstate(invalid="ignore"):
        t = (-b - np.sqrt(disc)) / (2 * a)
    z = o[2] + t * d[..., 2]
    ok = (disc >= 0) & (t > 0) & (z >= z0) & (z <= z1)
    return np.where(ok, t, np.inf)


def _sphere_hits(o, d, centre, radius):
    oc = o - np.asarray(centre)
    b = d @ oc
    c = oc @ oc - radius**2
    disc = b**2 - c
    with np.errstate(invalid="ignore"):
        t = -b - np.sqrt(disc)
    return np.where((disc >= 0) & (t > 0), t, np.inf)


def raycast(camera: Camera, shapes: Sequence[tuple]) -> tuple[np.ndarray, np.ndarray]:
    """Range depth of a scene: the z = 0 ground plus shapes.

    Shapes: ``("box", lo_xyz, hi_xyz)``, ``("cylinder", (cx, cy), radius, z0, z1)``,
    ``("sphere", centre_xyz, radius)`` (world ENU metres).

    Returns
    -------
    range_m : ndarray, shape (H, W)
        inf where nothing is hit (sky).
    hit : ndarray, shape (H, W), int
        -1 sky, 0 ground, k = 1.. for shape k - 1.
    """
    o = camera.pose.position_m
    d = camera.pixel_to_world_ray(pixel_centres(camera.intrinsics))
    with np.errstate(divide="ignore"):
        ground = np.where(d[..., 2] < 0, -o[2] / d[..., 2], np.inf)
    ts = [ground]
    for s in shapes:
        if s[0] == "box":
            ts.append(_box_hits(o, d, s[1], s[2]))
        elif s[0] == "cylinder":
            ts.append(_cylinder_hits(o, d, *s[1:]))
        elif s[0] == "sphere":
            ts.append(_sphere_hits(o, d, *s[1:]))
        else:
            raise ValueError(s[0])
    stack = np.stack(ts)
    rng = stack.min(axis=0)
    hit = np.where(np.isfinite(rng), np.argmin(stack, axis=0), -1)
    return rng, hit


def disparity_from_range(range_m: np.ndarray, camera: Camera, a: float, b: float) -> np.ndarray:
    """Affine disparity ``(1 / z - a) / b`` of a range image (z = z-depth); sky gives -a / b."""
    cos = pixel_to_ray(pixel_centres(camera.intrinsics), camera.intrinsics)[..., 2]
    with np.errstate(divide="ignore"):
        inv_z = np.where(np.isfinite(range_m), 1.0 / (range_m * cos), 0.0)
    return (inv_z - a) / b
