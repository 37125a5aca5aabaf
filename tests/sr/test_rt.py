"""The shipped real-time model ``rt`` and the sizes each method serves (issue 13)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from srvo.cli import main
from srvo.data.degrade import DegradeConfig, degrade_sequence
from srvo.sr.infer import (
    LEARNED_METHODS,
    WEIGHTS_DIR,
    OnnxModel,
    SuperResolver,
    check_output_size,
    served_sizes,
)
from srvo.sr.metrics import default_shave, psnr
from srvo.sr.pairs import degrade_lr, scale_of

RT_FILES = {(320, 240): "rt_x11-5.onnx", (192, 144): "rt_x11-3.onnx"}
# Measured on the fixture frame (the corridor render of conftest.sr_data, seq_02 frame 1,
# 0.4 % salt-and-pepper with seed 0): rt gains 6.5 dB (320x240) and 3.8 dB (192x144) over
# noisy bicubic and 1.0 / 1.0 dB over the switching median + bicubic. The asserted margins
# leave room for other onnxruntime versions, not for a broken model (an untrained one is the
# median + bicubic exactly and fails the second).
MARGIN_OVER_BICUBIC_DB = {(320, 240): 4.0, (192, 144): 2.5}
MARGIN_OVER_MEDIAN_DB = {(320, 240): 0.6, (192, 144): 0.6}


def test_rt_is_shipped_small_and_registered() -> None:
    assert "rt" in LEARNED_METHODS
    for lr_size, name in RT_FILES.items():
        path = WEIGHTS_DIR / name
        assert path.stat().st_size < 1_250_000  # one small file
        assert not path.with_name(name + ".data").exists()  # no external weights beside it
        info = OnnxModel(path).info  # onnxruntime reads it: no torch, no onnx package
        assert (info.arch, info.input_kind) == ("block", "lr")
        assert info.scale == scale_of(lr_size)


@pytest.mark.parametrize("lr_size", list(RT_FILES))
def test_rt_runs_on_onnxruntime_and_beats_the_baselines(
    lr_size: tuple[int, int], hr_frame: np.ndarray
) -> None:
    sr = SuperResolver("rt", backend="onnxruntime", precision="fp32")
    lr = degrade_lr(hr_frame, lr_size, seed=0, index=1)
    out = sr(lr)
    assert out.shape == (528, 704) and out.dtype == np.uint8
    model = sr.model_for(lr_size)
    assert model is not None and model.backend == "onnxruntime"
    assert model.path.name == RT_FILES[lr_size]
    shave = default_shave(scale_of(lr_size))
    gained = psnr(out, hr_frame, shave=shave)
    bicubic = psnr(SuperResolver("bicubic")(lr), hr_frame, shave=shave)
    median = psnr(SuperResolver("median_bicubic")(lr), hr_frame, shave=shave)
    assert gained > bicubic + MARGIN_OVER_BICUBIC_DB[lr_size]
    assert gained > median + MARGIN_OVER_MEDIAN_DB[lr_size]


def test_rt_refuses_sizes_it_does_not_serve() -> None:
    message = r"'rt' cannot produce 800x600: it serves only ×11/5 \(320x240 → 704x528\)"
    with pytest.raises(ValueError, match=message):
        SuperResolver("rt", size=(800, 600))
    with pytest.raises(ValueError, match="median_bicubic, median_lanczos\\) and 'paper' take any"):
        check_output_size("fast", (700, 500))
    sr = SuperResolver("rt", precision="fp32")
    served = r"it serves only ×11/5 \(320x240 → 704x528\) with input sides multiples of 5; ×11/3"
    with pytest.raises(
        ValueError, match=r"no shipped 'rt' model for 330x250 -> 704x528: " + served
    ):
        sr(np.zeros((250, 330), np.uint8))
    with pytest.raises(ValueError, match=r"for 256x192 -> 704x528: " + served):
        sr(np.zeros((192, 256), np.uint8))  # a clean scale (11/4), but not one rt serves
    # Another size on a served scale works: 640x480 at 11/5 -> 1408x1056.
    assert SuperResolver("rt", size=(1408, 1056))(np.zeros((480, 640), np.uint8)).shape == (
        1056,
        1408,
    )


@pytest.mark.parametrize("method", ["bicubic", "median_bicubic", "median_lanczos", "paper"])
def test_classical_methods_and_paper_take_any_size(method: str) -> None:
    check_output_size(method, (803, 601))  # no error
    out = SuperResolver(method, size=(803, 601))(np.full((240, 320), 90, np.uint8))
    assert out.shape == (601, 803)
    if method != "paper":  # downscaling too, and an odd size
        assert SuperResolver(method, size=(51, 37))(np.zeros((240, 320), np.uint8)).shape == (
            37,
            51,
        )


def test_served_sizes_text() -> None:
    assert served_sizes("median_lanczos") == "any input size to any output size"
    assert served_sizes("paper") == "any input size to any output size"
    text = served_sizes("rt")
    assert "×11/5 (320x240 → 704x528) with input sides multiples of 5" in text
    assert "×11/3 (192x144 → 704x528) with input sides multiples of 3" in text


def test_sr_list_shows_rt(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sr", "--list"]) == 0
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    assert set(lines) >= {"bicubic", "median_bicubic", "median_lanczos", "paper", "fast", "rt"}
    assert "learned" in lines["rt"] and served_sizes("rt") in lines["rt"]
    assert "[rt_x11-5.onnx (fp32), rt_x11-3.onnx (fp32)]" in lines["rt"]


def test_sr_command_names_the_served_sizes(
    sr_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lr_seq = tmp_path / "lr"
    degrade_sequence(sr_data / "seq_03", lr_seq, DegradeConfig(320, 240, noise=0.004, seed=1))
    out = tmp_path / "sr"
    assert main(["sr", str(lr_seq), str(out), "--method", "rt", "--size", "800x600"]) == 1
    assert "'rt' cannot produce 800x600: it serves only ×11/5" in capsys.readouterr().err
    assert not out.exists()
    assert (
        main(["sr", str(lr_seq), str(out), "--method", "median_bicubic", "--size", "800x600"]) == 0
    )
    assert main(["sr", str(lr_seq), str(tmp_path / "rt"), "--method", "rt"]) == 0
