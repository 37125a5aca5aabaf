"""ONNX export checked against torch; int8 quantisation with its PSNR gate."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
onnx = pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")

from srvo.sr.export import MAX_ABS_DIFF, export_onnx, model_inputs, probe_frame  # noqa: E402
from srvo.sr.models import build_model  # noqa: E402
from srvo.sr.pairs import iter_test_pairs  # noqa: E402
from srvo.sr.quantize import MAX_PSNR_LOSS_DB, quantize_int8  # noqa: E402
from srvo.sr.train import model_from_checkpoint  # noqa: E402

pytestmark = pytest.mark.usefixtures("torch_threads")


def _run(path: Path, x: np.ndarray) -> np.ndarray:
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return session.run(None, {"x": x})[0]


@pytest.mark.parametrize("name", ["lr", "paper"])
def test_exported_trained_model_matches_torch_at_every_size(
    name: str, tiny_runs: dict, exported: dict[str, Path], sr_data: Path
) -> None:
    model = model_from_checkpoint(tiny_runs[name][1].last)
    path = exported[name]
    assert not path.with_name(path.name + ".data").exists()  # one self-contained file
    sizes = [(320, 240)] if name == "lr" else [(320, 240), (192, 144)]
    for size in sizes:
        pair = next(iter_test_pairs([sr_data / "seq_02"], size, frames_per_sequence=1))
        x = model_inputs(model, pair.lr, (704, 528))
        with torch.no_grad():
            ref = model(torch.from_numpy(x)).numpy()
        got = _run(path, x)
        assert got.shape == (1, 1, 528, 704)
        assert np.max(np.abs(got - ref)) < MAX_ABS_DIFF
    meta = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    assert meta["srvo.arch"] == name
    assert meta["srvo.input_kind"] == ("lr" if name == "lr" else "hr")
    assert meta["srvo.scale"] == ("11/5" if name == "lr" else "")


def test_unshuffle_and_scale_11_3_export(tmp_path: Path) -> None:
    fast = build_model("paper_unshuffle", features=8)
    report = export_onnx(fast, tmp_path / "u.onnx")
    assert report.max_abs_diff < MAX_ABS_DIFF
    assert {s[2:] for s in report.checked_shapes} == {(528, 704)}
    lr = build_model("lr", scale="11/3", features=8, layers=1)
    torch.nn.init.normal_(lr.up.weight, std=0.05)  # a non-trivial residual path
    report = export_onnx(lr, tmp_path / "l.onnx")
    assert report.checked_shapes == ((1, 1, 144, 192),)
    x = model_inputs(lr, probe_frame(96, 72), (704, 528))  # another size: the graph is dynamic
    with torch.no_grad():
        ref = lr(torch.from_numpy(x)).numpy()
    got = _run(report.path, x)
    assert got.shape == (1, 1, 264, 352)
    assert np.max(np.abs(got - ref)) < MAX_ABS_DIFF


def test_int8_gate(exported: dict[str, Path], sr_data: Path, tmp_path: Path) -> None:
    calib = [p.lr for p in iter_test_pairs([sr_data / "seq_01"], (320, 240), frames_per_sequence=3)]
    check = [
        (p.lr, p.hr)
        for p in iter_test_pairs([sr_data / "seq_02"], (320, 240), frames_per_sequence=2)
    ]
    report = quantize_int8(exported["lr"], tmp_path / "lr.int8.onnx", calib, check, shave=3)
    assert report.kept == (report.loss_db < MAX_PSNR_LOSS_DB)
    assert report.path.exists() == report.kept
    assert np.isfinite(report.psnr_int8) and report.psnr_fp32 > 25
    if report.kept:
        nodes = {n.op_type for n in onnx.load(str(report.path)).graph.node}
        assert "QuantizeLinear" in nodes
        meta = {p.key: p.value for p in onnx.load(str(report.path)).metadata_props}
        assert meta["srvo.precision"] == "int8-qdq" and meta["srvo.scale"] == "11/5"
    with pytest.raises(ValueError, match="calibration"):
        quantize_int8(exported["lr"], tmp_path / "x.onnx", [], check)
