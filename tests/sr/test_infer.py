"""SuperResolver and OnnxModel: real onnxruntime sessions, inputs, outputs and errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from srvo.sr.infer import (
    LEARNED_METHODS,
    WEIGHTS_DIR,
    ModelLoadError,
    OnnxModel,
    SuperResolver,
    files_for_sizes,
    shipped_files,
    shipped_model,
)
from srvo.sr.pairs import iter_test_pairs


def test_onnx_model_info(exported: dict[str, Path]) -> None:
    model = OnnxModel(exported["lr"], threads=1)
    assert model.info.input_kind == "lr"
    assert str(model.info.scale) == "11/5"
    assert model.info.kwargs["features"] == 8
    assert OnnxModel(exported["paper"]).info.scale is None


def test_superresolver_uint8_and_float(exported: dict[str, Path], sr_data: Path) -> None:
    pair = next(iter_test_pairs([sr_data / "seq_02"], (320, 240), frames_per_sequence=1))
    for name in ("lr", "paper"):
        sr = SuperResolver("onnx", model=exported[name], size=(704, 528), threads=1)
        out = sr(pair.lr)
        assert out.shape == (528, 704) and out.dtype == np.uint8
        from_float = sr(pair.lr.astype(np.float32))  # float frames use the 0-255 scale
        np.testing.assert_array_equal(out, from_float)
        np.testing.assert_array_equal(sr(pair.lr.astype(np.float64)), out)


def test_hr_model_serves_both_scales(exported: dict[str, Path], sr_data: Path) -> None:
    sr = SuperResolver("onnx", model=exported["paper"])
    for size in ((320, 240), (192, 144)):
        pair = next(iter_test_pairs([sr_data / "seq_02"], size, frames_per_sequence=1))
        assert sr(pair.lr).shape == (528, 704)


def test_wrong_input_size_for_a_fixed_scale_model(exported: dict[str, Path]) -> None:
    sr = SuperResolver("onnx", model=exported["lr"])
    with pytest.raises(
        ValueError, match=r"serves scale 11/5 only .*: a 192x144 input cannot give 704x528"
    ):
        sr(np.zeros((144, 192), np.uint8))


@pytest.mark.parametrize(
    ("frame", "error", "message"),
    [
        (np.zeros((240, 320), np.int16), ValueError, "uint8 or float32"),
        (np.zeros((240, 320, 3), np.uint8), ValueError, "2-D"),
        ([[0, 1], [2, 3]], TypeError, "numpy array"),
    ],
)
def test_bad_frames(exported: dict[str, Path], frame: object, error: type, message: str) -> None:
    sr = SuperResolver("onnx", model=exported["paper"])
    with pytest.raises(error, match=message):
        sr(frame)  # type: ignore[arg-type]


def test_missing_and_corrupt_model_files(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no such model file"):
        SuperResolver("onnx", model=tmp_path / "missing.onnx")
    corrupt = tmp_path / "corrupt.onnx"
    corrupt.write_bytes(b"\x08\x07garbage" * 10)
    with pytest.raises(ModelLoadError, match="not a loadable ONNX model"):
        SuperResolver("onnx", model=corrupt)
    assert issubclass(ModelLoadError, ValueError)


def test_bad_methods() -> None:
    with pytest.raises(ValueError, match="unknown SR method"):
        SuperResolver("edsr")
    with pytest.raises(ValueError, match="needs a model file"):
        SuperResolver("onnx")
    with pytest.raises(ValueError, match="classical"):
        SuperResolver("bicubic", model="x.onnx")


def test_shipped_weights() -> None:
    assert set(LEARNED_METHODS) == {"paper", "fast", "rt"}
    assert shipped_model("paper", None, (704, 528)).parent == WEIGHTS_DIR
    for lr_size in ((320, 240), (192, 144)):
        sr = SuperResolver("fast")
        out = sr(np.full((lr_size[1], lr_size[0]), 90, np.uint8))
        assert out.shape == (528, 704)
        assert np.abs(out.astype(int) - 90).max() <= 3  # a flat frame stays flat
        assert abs(float(out.mean()) - 90) < 0.5
    with pytest.raises(ValueError, match="no shipped 'fast' model for 160x120"):
        SuperResolver("fast")(np.zeros((120, 160), np.uint8))
    paper = SuperResolver("paper")
    assert paper(np.full((144, 192), 90, np.uint8)).shape == (528, 704)
    chosen = {s: paper.model_for(s) for s in ((320, 240), (192, 144), (352, 264))}
    assert {s: m.path.name for s, m in chosen.items() if m is not None} == {
        (320, 240): "paper_x11-5.onnx",  # fine-tuned for 11/5
        (192, 144): "paper_x11-3.onnx",  # fine-tuned for 11/3
        (352, 264): "paper.onnx",  # any other scale: the mixed-scale model
    }


def test_shipped_files_follow_the_files_a_weights_folder_holds(tmp_path: Path) -> None:
    sizes, hr = ((320, 240), (192, 144)), (704, 528)
    shipped = shipped_files("paper", sizes, hr)
    assert {s: p.name for s, p in shipped.items()} == {
        sizes[0]: "paper_x11-5.onnx",
        sizes[1]: "paper_x11-3.onnx",
    }
    models = {s: SuperResolver("paper").model_for(s) for s in sizes}
    assert shipped == {s: m.path for s, m in models.items() if m is not None}  # what runs
    # A folder with the mixed-scale file only: it serves both sizes.
    (tmp_path / "paper.onnx").write_bytes((WEIGHTS_DIR / "paper.onnx").read_bytes())
    assert shipped_files("paper", sizes, hr, weights=tmp_path) == dict.fromkeys(
        sizes, tmp_path / "paper.onnx"
    )
    # Fixed-scale methods: a size without its file, and int8 where none passed the gate.
    (tmp_path / "fast_x11-3.onnx").write_bytes((WEIGHTS_DIR / "fast_x11-3.onnx").read_bytes())
    assert shipped_files("fast", sizes, hr, weights=tmp_path) == {
        sizes[1]: tmp_path / "fast_x11-3.onnx"
    }
    assert shipped_files("fast", sizes, hr, precision="int8", weights=tmp_path) == {}
    assert shipped_files("paper", sizes, hr, precision="int8") == {}  # no int8 paper shipped


def test_files_for_sizes_assigns_each_size_one_file(exported: dict[str, Path]) -> None:
    sizes, hr = ((320, 240), (192, 144)), (704, 528)
    lr, paper = exported["lr"], exported["paper"]  # scale 11/5 and scale-free
    assert files_for_sizes([lr, paper], sizes, hr) == {sizes[0]: lr, sizes[1]: paper}
    assert files_for_sizes([paper, lr], sizes, hr) == {sizes[0]: lr, sizes[1]: paper}
    assert files_for_sizes([paper], sizes, hr) == dict.fromkeys(sizes, paper)
    # Two scale-free files: one per size, in the order given (the shipped paper pair).
    tuned = WEIGHTS_DIR / "paper_x11-3.onnx"
    both = files_for_sizes([WEIGHTS_DIR / "paper.onnx", tuned], sizes, hr)
    assert both == {sizes[0]: WEIGHTS_DIR / "paper.onnx", sizes[1]: tuned}
    with pytest.raises(ValueError, match=r"serves \[\(192, 144\)\]"):
        files_for_sizes([lr], sizes, hr)
    with pytest.raises(ValueError, match="scale 11/5 maps none of"):
        files_for_sizes([lr, paper], [(192, 144)], hr)
