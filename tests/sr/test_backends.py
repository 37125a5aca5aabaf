"""Inference backends: selection, thread settings, and outputs equal to onnxruntime fp32.

OpenVINO is in the ``dev`` extra, so these tests run it rather than skip it. Tolerances (on the
``[0, 1]`` output scale): fp32 backends agree to 1e-4 (float summation order only); int8 QDQ
models run by OpenVINO agree with onnxruntime's int8 to 3/255 per pixel and lose < 0.05 dB
PSNR against fp32 (the shipping gate).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from srvo.sr import backends
from srvo.sr.backends import (
    OnnxruntimeSession,
    OpenVinoSession,
    available_backends,
    fastest_session,
    native_bf16,
    open_session,
    resolve_backend,
)
from srvo.sr.infer import WEIGHTS_DIR, OnnxModel, SuperResolver, list_models
from srvo.sr.metrics import psnr
from srvo.sr.pairs import iter_test_pairs

FP32_TOL = 1e-4


def test_both_cpu_backends_are_installed_for_tests() -> None:
    assert available_backends() == ("onnxruntime", "openvino")


def test_resolve_backend(monkeypatch: pytest.MonkeyPatch) -> None:
    assert resolve_backend("openvino") == "openvino"
    assert resolve_backend("auto") == "onnxruntime"  # no shape to measure: the default
    with pytest.raises(ValueError, match="unknown backend"):
        resolve_backend("tensorrt")
    monkeypatch.setattr(backends, "_installed", lambda module: module != "openvino")
    with pytest.raises(ImportError, match=r"srvo\[openvino\]"):
        resolve_backend("openvino")
    with pytest.raises(ImportError, match="not installed"):
        SuperResolver("fast", backend="openvino")


def test_cuda_provider_comes_first_when_a_gpu_answers(monkeypatch: pytest.MonkeyPatch) -> None:
    assert backends.ort_providers() == ["CPUExecutionProvider"]  # no GPU on CI
    monkeypatch.setattr(backends, "cuda_available", lambda: True)
    assert backends.ort_providers() == ["CUDAExecutionProvider", "CPUExecutionProvider"]


@pytest.mark.parametrize("name", ["lr", "paper"])
def test_backends_equal_onnxruntime_fp32(
    exported: dict[str, Path], sr_data: Path, name: str
) -> None:
    pair = next(iter_test_pairs([sr_data / "seq_02"], (320, 240), frames_per_sequence=1))
    lr = pair.lr.astype(np.float32) / 255
    ref = OnnxModel(exported[name], backend="onnxruntime")(lr, (704, 528))
    ov = OnnxModel(exported[name], backend="openvino")
    assert ov.backend == "openvino" and isinstance(ov.session, OpenVinoSession)
    out = ov(lr, (704, 528))
    assert out.shape == ref.shape == (528, 704)
    assert float(np.abs(out - ref).max()) < FP32_TOL
    np.testing.assert_array_equal(ov(lr, (704, 528)), out)  # the cached compiled model


def test_shipped_fast_on_every_backend(sr_data: Path) -> None:
    pairs = list(iter_test_pairs([sr_data / "seq_02"], (320, 240), frames_per_sequence=2))
    fp32 = SuperResolver("fast", backend="onnxruntime", precision="fp32")
    int8 = {b: SuperResolver("fast", backend=b, precision="int8") for b in available_backends()}
    for pair in pairs:
        ref = fp32.model_for((320, 240))
        assert ref is not None and ref.path.name == "fast_x11-5.onnx"
        ref_out = ref(pair.lr.astype(np.float32) / 255, (704, 528))
        ov = SuperResolver("fast", backend="openvino", precision="fp32").model_for((320, 240))
        assert ov is not None
        assert float(np.abs(ov(pair.lr.astype(np.float32) / 255, (704, 528)) - ref_out).max()) < (
            FP32_TOL
        )
        gain = psnr(fp32(pair.lr), pair.hr)
        outs = {b: sr(pair.lr) for b, sr in int8.items()}
        for b, out in outs.items():
            assert psnr(out, pair.hr) > gain - 0.05, b  # the int8 gate holds on each backend
        diff = np.abs(outs["openvino"].astype(int) - outs["onnxruntime"])
        assert int(diff.max()) <= 3


def test_auto_measures_and_caches(exported: dict[str, Path]) -> None:
    backends._CHOSEN.clear()
    session, timings = fastest_session(exported["lr"], (1, 1, 120, 160), threads=1)
    assert set(timings) == {"onnxruntime", "openvino"}
    assert session.backend == min(timings, key=timings.__getitem__)
    again, second = fastest_session(exported["lr"], (1, 1, 120, 160), threads=1)
    assert second == {} and again.backend == session.backend  # cached: no second measurement
    backends._CHOSEN.clear()
    model = OnnxModel(exported["lr"], backend="auto", output_size=(704, 528))
    assert set(model.timings) == {"onnxruntime", "openvino"}
    assert model.probe_shape((704, 528)) == (1, 1, 120, 160)  # half the sides, multiples of 5
    assert model.backend == min(model.timings, key=model.timings.__getitem__)


def test_threads_reach_the_backends(exported: dict[str, Path]) -> None:
    ort = open_session(exported["lr"], backend="onnxruntime", threads=2)
    assert isinstance(ort, OnnxruntimeSession)
    assert ort.session.get_session_options().intra_op_num_threads == 2
    ov = open_session(exported["lr"], backend="openvino", threads=2)
    assert isinstance(ov, OpenVinoSession)
    assert ov._config["INFERENCE_NUM_THREADS"] == 2
    with pytest.raises(ValueError, match="at least 1"):
        SuperResolver("fast", threads=0)


def test_bf16_only_where_the_cpu_has_it(exported: dict[str, Path]) -> None:
    with pytest.raises(ValueError, match="needs backend='openvino'"):
        open_session(exported["lr"], backend="onnxruntime", precision="bf16")
    if native_bf16():
        session = open_session(exported["lr"], backend="openvino", precision="bf16")
        assert session.precision == "bf16"
    else:
        with pytest.raises(ValueError, match="AVX512-BF16 or AMX"):
            open_session(exported["lr"], backend="openvino", precision="bf16")


def test_fast_uses_the_gated_int8_file_by_default() -> None:
    from srvo.sr import infer

    auto = SuperResolver("fast").model_for((320, 240))
    assert auto is not None and auto.path.name == "fast_x11-5.int8.onnx"
    assert auto.precision == "int8"
    fp32 = SuperResolver("fast", precision="fp32").model_for((192, 144))
    assert fp32 is not None and fp32.path.name == "fast_x11-3.onnx"
    paper = SuperResolver("paper", precision="auto").model_for((320, 240))
    assert paper is not None and paper.path.name == "paper_x11-5.onnx"  # no int8 passed the gate
    with pytest.raises(ValueError, match="no int8 'paper' model passed"):
        infer.shipped_model("paper", None, (704, 528), precision="int8")


def test_list_models_says_which_sizes() -> None:
    rows = {e.method: e for e in list_models()}
    assert rows["median_bicubic"].serves == "any input size to any output size"
    assert "any input size" in rows["paper"].serves
    assert "×11/5 (320x240 → 704x528) with input sides multiples of 5" in rows["fast"].serves
    assert "×11/3 (192x144 → 704x528) with input sides multiples of 3" in rows["fast"].serves
    assert "fast_x11-5.int8.onnx (int8)" in rows["fast"].files
    assert all((WEIGHTS_DIR / f.split()[0]).is_file() for e in rows.values() for f in e.files)


def test_classical_methods_serve_any_size() -> None:
    frame = np.random.default_rng(0).integers(1, 255, (37, 53)).astype(np.uint8)
    for size in ((53, 37), (101, 29), (8, 8), (704, 528)):
        assert SuperResolver("median_lanczos", size=size)(frame).shape == size[::-1]
