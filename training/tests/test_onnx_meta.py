"""Metadata writing and the contract check, on a tiny real ONNX model built with the onnx
helper API and run through ONNX Runtime (no torch needed)."""

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from onnx import TensorProto, helper, numpy_helper

from rgs_train.onnx_meta import ModelCheckError, check_model, get_metadata, rgs_metadata, set_metadata


def tiny_model(batch="N", opset=17, size=256, n_out=3):
    w = numpy_helper.from_array(np.arange(9, dtype=np.float32).reshape(3, 3) / 10, "W")
    b = numpy_helper.from_array(np.array([0.1, -0.2, 0.3], np.float32)[:n_out], "B")
    if n_out != 3:
        w = numpy_helper.from_array(np.ones((3, n_out), np.float32), "W")
    nodes = [
        helper.make_node("GlobalAveragePool", ["input"], ["pooled"]),
        helper.make_node("Flatten", ["pooled"], ["flat"]),
        helper.make_node("Gemm", ["flat", "W", "B"], ["logits"]),
    ]
    g = helper.make_graph(
        nodes, "tiny",
        [helper.make_tensor_value_info("input", TensorProto.FLOAT, [batch, 3, size, size])],
        [helper.make_tensor_value_info("logits", TensorProto.FLOAT, [batch, n_out])],
        [w, b],
    )
    return helper.make_model(g, opset_imports=[helper.make_opsetid("", opset)], ir_version=8)


def test_metadata_values():
    md = rgs_metadata("mobilenet_v3_small")
    assert md == {
        "rgs.classes": "no_deploy,coral,deploy", "rgs.level": "patch", "rgs.input": "256x256",
        "rgs.mean": "0.485,0.456,0.406", "rgs.std": "0.229,0.224,0.225", "rgs.output": "logits",
        "rgs.backbone": "mobilenet_v3_small", "rgs.labeling_scheme": "human-patch",
    }
    with pytest.raises(ValueError, match="rgs.level"):
        rgs_metadata("x", level="frame")
    with pytest.raises(ValueError, match="backbone"):
        rgs_metadata("")


def test_write_check_and_run(tmp_path):
    m = tiny_model()
    m.metadata_props.add(key="author", value="test")
    set_metadata(m, rgs_metadata("tiny", extra={"rgs.train_size": "128x128"}))
    set_metadata(m, rgs_metadata("tiny2"))  # replaces, does not duplicate
    path = tmp_path / "tiny.onnx"
    onnx.save(m, str(path))
    md = check_model(path)
    assert md["rgs.backbone"] == "tiny2" and md["author"] == "test"
    assert [p.key for p in onnx.load(str(path)).metadata_props].count("rgs.backbone") == 1
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    assert sess.get_modelmeta().custom_metadata_map["rgs.classes"] == "no_deploy,coral,deploy"
    x = np.ones((5, 3, 256, 256), np.float32)
    y = sess.run(None, {"input": x})[0]
    assert y.shape == (5, 3)
    assert np.allclose(y[0], np.ones(3) @ (np.arange(9).reshape(3, 3) / 10) + [0.1, -0.2, 0.3], atol=1e-6)


def test_check_refuses_missing_metadata():
    m = tiny_model()
    with pytest.raises(ModelCheckError, match="metadata_props lack"):
        check_model(m)


def test_check_refuses_fixed_batch():
    m = tiny_model(batch=4)
    set_metadata(m, rgs_metadata("tiny"))
    with pytest.raises(ModelCheckError, match="dynamic N"):
        check_model(m)


def test_check_refuses_old_opset():
    m = tiny_model(opset=13)
    set_metadata(m, rgs_metadata("tiny"))
    with pytest.raises(ModelCheckError, match="opset 13"):
        check_model(m)


def test_check_refuses_wrong_size_and_classes():
    m = tiny_model(size=224)
    set_metadata(m, rgs_metadata("tiny"))
    with pytest.raises(ModelCheckError, match="rgs.input"):
        check_model(m)
    m = tiny_model()
    set_metadata(m, {**rgs_metadata("tiny"), "rgs.classes": "coral,coral,deploy"})
    with pytest.raises(ModelCheckError, match="distinct"):
        check_model(m)
    m = tiny_model()
    set_metadata(m, {**rgs_metadata("tiny"), "rgs.output": "scores"})
    with pytest.raises(ModelCheckError, match="rgs.output"):
        check_model(m)


def test_cli_check(tmp_path, capsys):
    from rgs_train.cli import main

    good = tiny_model()
    set_metadata(good, rgs_metadata("tiny"))
    onnx.save(good, str(tmp_path / "good.onnx"))
    onnx.save(tiny_model(), str(tmp_path / "bad.onnx"))
    assert main(["check", str(tmp_path / "good.onnx")]) == 0
    assert main(["check", str(tmp_path / "good.onnx"), str(tmp_path / "bad.onnx")]) == 1
    assert "metadata_props lack" in capsys.readouterr().err
