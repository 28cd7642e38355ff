"""The onnxruntime adapter: model interface, metadata, running, and its error messages."""

import numpy as np
import pytest
from onnx import helper

from meshtwin.perception._ort import format_shape, load_session, run
from meshtwin.perception.base import PerceptionError

from .onnx_graphs import channel_mean_model, constant_model, save_model


def test_load_session_exposes_names_shapes_and_metadata(tmp_path):
    path = constant_model(
        tmp_path / "det.onnx",
        {"images": (1, 3, "height", "width")},
        {"output0": np.ones((1, 6, 5)), "output1": np.zeros((1, 2, 4, 4))},
        metadata={"names": "{0: 'person', 1: 'car'}", "task": "segment"},
    )
    m = load_session(path, "YOLO detector")
    assert m.label == "det.onnx"
    assert m.input_names == ("images",)
    assert m.output_names == ("output0", "output1")
    assert m.inputs[0].shape == (1, 3, "height", "width")
    assert m.inputs[0].dtype == np.float32
    assert m.output("output1").shape == (1, 2, 4, 4)
    assert m.input("nope") is None
    assert dict(m.metadata) == {"names": "{0: 'person', 1: 'car'}", "task": "segment"}
    assert m.describe_inputs() == "'images' (1, 3, height, width)"


def test_run_returns_outputs_by_name_and_casts_feeds(tmp_path):
    m = load_session(channel_mean_model(tmp_path / "d.onnx"), "depth model")
    x = np.arange(2 * 3 * 4, dtype=np.float64).reshape(1, 3, 2, 4)  # float64 is cast
    out = run(m, {"image": x})
    assert set(out) == {"depth"}
    np.testing.assert_allclose(out["depth"], x.mean(axis=1), rtol=1e-6)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(PerceptionError, match=r"depth\.onnx: depth model file not found"):
        load_session(tmp_path / "depth.onnx", "depth model")


def test_directory_is_not_a_model(tmp_path):
    with pytest.raises(PerceptionError, match="is not a file"):
        load_session(tmp_path, "depth model")


def test_unreadable_file_gives_a_perception_error_not_an_onnxruntime_one(tmp_path):
    bad = tmp_path / "broken.onnx"
    bad.write_bytes(b"this is not a protobuf \x00\x01\x02")
    with pytest.raises(PerceptionError, match=r"^broken\.onnx: cannot load the SAM encoder"):
        load_session(bad, "SAM encoder")


def test_run_names_missing_and_unknown_feeds(tmp_path):
    m = load_session(channel_mean_model(tmp_path / "d.onnx"), "depth model")
    with pytest.raises(PerceptionError, match=r"missing \['image'\], unknown \['input'\]"):
        run(m, {"input": np.zeros((1, 3, 2, 2), np.float32)})


def test_run_rejects_a_wrong_static_dimension_with_both_shapes(tmp_path):
    path = constant_model(tmp_path / "c.onnx", {"x": (1, 3, 8, 8)}, {"y": np.zeros(2)})
    m = load_session(path, "test model")
    with pytest.raises(PerceptionError) as err:
        run(m, {"x": np.zeros((1, 3, 8, 9), np.float32)})
    assert "c.onnx: input 'x' expects shape (1, 3, 8, 8), got (1, 3, 8, 9)" in str(err.value)
    with pytest.raises(PerceptionError, match=r"no outputs named \['z'\]"):
        run(m, {"x": np.zeros((1, 3, 8, 8), np.float32)}, ("z",))


def test_runtime_failure_is_wrapped(tmp_path):
    # A dynamic dimension accepts any size, but the graph's Add then fails to broadcast.
    nodes = [helper.make_node("Add", ["a", "b"], ["c"])]
    ins = [
        helper.make_tensor_value_info("a", 1, ["n"]),
        helper.make_tensor_value_info("b", 1, ["m"]),
    ]
    outs = [helper.make_tensor_value_info("c", 1, [None])]
    m = load_session(save_model(tmp_path / "add.onnx", nodes, ins, outs), "test model")
    with pytest.raises(PerceptionError, match=r"^add\.onnx: the test model failed to run"):
        run(m, {"a": np.zeros(3, np.float32), "b": np.zeros(4, np.float32)})


def test_format_shape():
    assert format_shape((1, "n", None)) == "(1, n, ?)"
    assert format_shape((5,)) == "(5,)"
