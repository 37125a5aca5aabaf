"""Tiny real trainings: loss goes down, checkpoints, resume, validation, settings."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from srvo.sr.augment import AugmentConfig  # noqa: E402
from srvo.sr.metrics import psnr  # noqa: E402
from srvo.sr.pairs import iter_test_pairs  # noqa: E402
from srvo.sr.train import (  # noqa: E402
    TrainConfig,
    load_checkpoint,
    model_from_checkpoint,
    parse_model_args,
    run_model,
    train,
)

pytestmark = pytest.mark.usefixtures("torch_threads")


def test_paper_training_learns(tiny_runs: dict) -> None:
    _, result = tiny_runs["paper"]
    losses = [row["loss"] for row in result.history]
    assert len(losses) == 2
    assert losses[1] < 0.7 * losses[0]  # from random weights the first epochs drop fast


def test_lr_training_writes_history_and_checkpoints(tiny_runs: dict) -> None:
    config, result = tiny_runs["lr"]
    assert len(result.history) == 3
    assert all(math.isfinite(row["val_psnr"]) and row["val_psnr"] > 25 for row in result.history)
    weight = model_from_checkpoint(result.last).up.weight.detach()
    assert float(weight.abs().sum()) > 0  # the zero-initialised upsampling conv has learned
    assert result.best_psnr == max(row["val_psnr"] for row in result.history)
    assert json.loads((Path(config.out) / "history.json").read_text()) == result.history
    ckpt = load_checkpoint(result.last)
    assert ckpt["arch"] == "lr" and ckpt["epoch"] == 2
    assert ckpt["config"]["lr_sizes"] == [[320, 240]]
    assert ckpt["kwargs"]["scale"] == "11/5"
    split = json.loads((Path(config.out) / "split.json").read_text())
    assert split == {"train": ["seq_01"], "val": ["seq_02"], "test": ["seq_03"]}


def test_paper_training_runs_both_scales(tiny_runs: dict, sr_data: Path) -> None:
    config, result = tiny_runs["paper"]
    assert config.batch == 8  # the paper's batch size for its network
    model = model_from_checkpoint(result.best)
    for size in config.lr_sizes:
        pair = next(iter_test_pairs([sr_data / "seq_02"], size, frames_per_sequence=1))
        out = run_model(model, pair.lr, 704, 528)
        assert out.shape == (528, 704) and out.dtype == np.uint8


def test_resume_continues(tiny_runs: dict, tmp_path: Path) -> None:
    config, result = tiny_runs["lr"]
    more = replace(config, out=str(tmp_path / "resumed"), epochs=4, val_frames=0)
    resumed = train(more, resume=result.last)
    assert [row["epoch"] for row in resumed.history] == [1.0, 2.0, 3.0, 4.0]
    assert resumed.history[:3] == result.history
    ckpt = load_checkpoint(resumed.last)
    assert ckpt["epoch"] == 3
    assert ckpt["scheduler"]["last_epoch"] == 4


def test_init_starts_from_weights(tiny_runs: dict, tmp_path: Path) -> None:
    config, result = tiny_runs["lr"]
    tuned = train(
        replace(config, out=str(tmp_path / "ft"), epochs=1, val_frames=0), init=result.last
    )
    assert len(tuned.history) == 1
    assert load_checkpoint(tuned.last)["epoch"] == 0


def test_init_from_an_exported_onnx_file(tiny_runs: dict, tmp_path: Path) -> None:
    """``init`` also takes a ``.onnx`` from ``srvo export``: the weights come back exactly."""
    from srvo.sr.export import export_onnx, onnx_weights

    config, result = tiny_runs["lr"]
    onnx_path = tmp_path / "lr.onnx"
    export_onnx(model_from_checkpoint(result.last), onnx_path)
    trained = load_checkpoint(result.last)["state_dict"]
    found = onnx_weights(onnx_path)
    assert found.arch == "lr"
    for key, value in trained.items():
        assert torch.equal(found.tensors[key], value), key
    # one epoch at learning rate ~0 leaves the weights where the file put them
    tuned = train(
        replace(config, out=str(tmp_path / "ft"), epochs=1, val_frames=0, lr=1e-12),
        init=onnx_path,
    )
    state = load_checkpoint(tuned.last)["state_dict"]
    assert all(torch.allclose(state[k], trained[k], atol=1e-9) for k in trained)
    wider = replace(
        config, out=str(tmp_path / "w"), model_kwargs={**config.model_kwargs, "features": 9}
    )
    with pytest.raises(ValueError, match="other shapes"):
        train(wider, init=onnx_path)
    paper = replace(config, out=str(tmp_path / "p"), model="paper", model_kwargs={})
    with pytest.raises(ValueError, match="not 'paper'"):
        train(paper, init=onnx_path)
    with pytest.raises(FileNotFoundError):
        train(replace(config, out=str(tmp_path / "m")), init=tmp_path / "missing.onnx")


def test_init_may_add_zero_initialised_parts_but_not_drop_weights(
    sr_data: Path, tmp_path: Path
) -> None:
    base = TrainConfig(
        data=str(sr_data),
        out=str(tmp_path / "plain"),
        model="block",
        model_kwargs={"features": 4, "layers": 1, "slope": 0.1},
        lr_sizes=[(192, 144)],
        patch=66,
        epochs=1,
        patches_per_frame=2,
        batch_size=4,
        val_frames=0,
        progress=False,
    )
    plain = train(base)
    with_front = replace(
        base, out=str(tmp_path / "front"), model_kwargs={**base.model_kwargs, "front": 2}
    )
    tuned = train(with_front, init=plain.last)  # the front end starts at zero: allowed
    state = load_checkpoint(tuned.last)["state_dict"]
    assert "front_head.weight" in state
    with pytest.raises(ValueError, match=r"weights the model does not have: .*front"):
        train(replace(base, out=str(tmp_path / "back")), init=tuned.last)


def test_resume_rejects_another_model(tiny_runs: dict, tmp_path: Path) -> None:
    config, _ = tiny_runs["paper"]
    _, lr_result = tiny_runs["lr"]
    with pytest.raises(ValueError, match="not 'paper'"):
        train(replace(config, out=str(tmp_path / "x")), resume=lr_result.last)


def test_seeded_training_is_reproducible(sr_data: Path, tmp_path: Path) -> None:
    base = TrainConfig(
        data=str(sr_data),
        out=str(tmp_path / "a"),
        model="lr",
        model_kwargs={"features": 4, "layers": 1},
        lr_sizes=[(192, 144)],
        epochs=1,
        patches_per_frame=8,
        val_frames=0,
        progress=False,
        seed=3,
    )
    a = train(base)
    b = train(replace(base, out=str(tmp_path / "b")))
    assert a.history[0]["loss"] == b.history[0]["loss"]
    sa, sb = load_checkpoint(a.last)["state_dict"], load_checkpoint(b.last)["state_dict"]
    assert all(torch.equal(sa[k], sb[k]) for k in sa)


def test_camera_degradations_with_photos_train_reproducibly(sr_data: Path, tmp_path: Path) -> None:
    """``degradations="camera"`` + ``photos``: real per-patch draws over renders and photos.

    The photos enlarge the epoch (each visited ``photo_repeat`` times), two seeded runs give the
    same weights, and another seed gives other weights (the draws are not ignored).
    """
    pytest.importorskip("skimage")
    base = TrainConfig(
        data=str(sr_data),
        out=str(tmp_path / "a"),
        model="lr",
        model_kwargs={"features": 4, "layers": 1},
        lr_sizes=[(320, 240)],
        patch=44,
        batch_size=8,
        epochs=1,
        patches_per_frame=2,
        val_frames=1,
        progress=False,
        seed=5,
        degradations="camera",
        photos=True,
        photo_repeat=1,
    )
    a = train(base)
    b = train(replace(base, out=str(tmp_path / "b")))
    c = train(replace(base, out=str(tmp_path / "c"), seed=6))
    assert a.history[0]["loss"] == b.history[0]["loss"]
    assert a.history[0]["loss"] != c.history[0]["loss"]
    sa, sb = load_checkpoint(a.last)["state_dict"], load_checkpoint(b.last)["state_dict"]
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert math.isfinite(a.best_psnr)
    assert load_checkpoint(a.last)["config"]["degradations"] == "camera"
    # validation (the selection criterion) averages the kernels, not the paper's alone
    model = model_from_checkpoint(a.last)
    split = json.loads((tmp_path / "a" / "split.json").read_text())
    val = [sr_data / name for name in split["val"]]
    per_kernel = {}
    for kernel in ("bicubic_aa", "area", "decimate"):
        pairs = iter_test_pairs(val, (320, 240), frames_per_sequence=1, seed=5, kernel=kernel)
        scores = [psnr(run_model(model, p.lr, 704, 528), p.hr, shave=3) for p in pairs]
        per_kernel[kernel] = float(np.mean(scores))
    assert a.history[-1]["val_psnr"] == pytest.approx(np.mean(list(per_kernel.values())))
    assert per_kernel["decimate"] != pytest.approx(per_kernel["bicubic_aa"])
    plain = train(replace(base, out=str(tmp_path / "p"), degradations="paper", photos=False))
    # 15 training photos × 1 visit × 2 patches join the render's 6 frames × 2 patches
    assert a.history[0]["steps"] > plain.history[0]["steps"]


def test_checkpoint_errors(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable"):
        load_checkpoint(bad)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(1)}, other)
    with pytest.raises(ValueError, match="not an srvo SR checkpoint"):
        load_checkpoint(other)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"loss": "huber"}, "loss"),
        ({"amp": "fp16"}, "amp"),
        ({"epochs": 0}, "positive"),
        ({"lr": 0.0}, "learning rate"),
        ({"degradations": "jpeg"}, "degradations"),
        ({"photos": True}, "photos need"),
        ({"degradations": "camera", "photos": True, "photo_repeat": 0}, "photo_repeat"),
        ({"augment": {"blur_prob": 0.1}}, "augment settings need"),
        ({"degradations": "camera", "augment": {"blurr": 0.1}}, "unknown augment keys"),
        ({"degradations": "camera", "augment": {"blur_prob": 2.0}}, "blur_prob"),
    ],
)
def test_bad_settings(sr_data: Path, tmp_path: Path, change: dict, message: str) -> None:
    config = replace(TrainConfig(data=str(sr_data), out=str(tmp_path)), **change)
    with pytest.raises(ValueError, match=message):
        train(config)


def test_config_round_trip_and_model_args() -> None:
    config = TrainConfig(data="d", out="o", noise_range=(0.001, 0.01))
    assert TrainConfig.from_dict(config.to_dict()) == config
    camera = TrainConfig(
        data="d", out="o", degradations="camera", augment={"shot": (0.0, 3e-4), "jpeg_prob": 0.2}
    )
    back = TrainConfig.from_dict(json.loads(json.dumps(camera.to_dict())))
    assert back.augment_config() == camera.augment_config()
    aug = camera.augment_config()
    assert aug is not None and aug.shot == (0.0, 3e-4) and aug.jpeg_prob == 0.2
    assert aug.blur_prob == AugmentConfig().blur_prob  # the rest keep their defaults
    assert TrainConfig(data="d", out="o").augment_config() is None
    with pytest.raises(ValueError, match="unknown training options"):
        TrainConfig.from_dict({"data": "d", "out": "o", "momentum": 0.9})
    assert parse_model_args(["features=48", "scale=11/5", "denoise=False"]) == {
        "features": 48,
        "scale": "11/5",
        "denoise": False,
    }
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_model_args(["features"])
