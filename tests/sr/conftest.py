"""Fixtures for the SR tests: two small rendered sequences and a tiny trained model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from srvo.data.synth import SynthConfig, synthesize


@pytest.fixture
def rng() -> np.random.Generator:
    """Seed-pinned so tests never flap."""
    return np.random.default_rng(0)


@pytest.fixture(scope="session")
def sr_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three 704×528 sequences (room: 6 frames, corridor: 3, open: 2): train, validation, test."""
    root = tmp_path_factory.mktemp("sr_data")
    synthesize(root / "seq_01", SynthConfig(frames=6, width=704, height=528, scene="room", seed=3))
    synthesize(
        root / "seq_02", SynthConfig(frames=3, width=704, height=528, scene="corridor", seed=4)
    )
    synthesize(root / "seq_03", SynthConfig(frames=2, width=704, height=528, scene="open", seed=5))
    return root


@pytest.fixture(scope="session")
def hr_frame(sr_data: Path) -> np.ndarray:
    """One 704×528 uint8 ground-truth frame."""
    from srvo.data.sequence import Sequence

    seq = Sequence(sr_data / "seq_02")
    frame = seq.frame(1)
    seq.close()
    return frame


@pytest.fixture(scope="session")
def torch_threads() -> None:
    """One torch thread in tests (the machine has two cores)."""
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def tiny_runs(sr_data: Path, tmp_path_factory: pytest.TempPathFactory, torch_threads: None) -> dict:
    """Real (tiny) trainings: an 'lr' model at 11/5 and a narrow 'paper' model."""
    from srvo.sr.train import TrainConfig, train

    root = tmp_path_factory.mktemp("runs")
    common = {"data": str(sr_data), "patches_per_frame": 24, "progress": False, "val_frames": 1}
    lr_cfg = TrainConfig(
        out=str(root / "lr"),
        model="lr",
        model_kwargs={"features": 8, "layers": 1},
        lr_sizes=[(320, 240)],
        patch=44,
        epochs=3,
        lr=2e-3,
        batch_size=8,
        **common,  # type: ignore[arg-type]
    )
    paper_cfg = TrainConfig(
        out=str(root / "paper"),
        model="paper",
        model_kwargs={"features": 8},
        epochs=2,
        lr=1e-3,
        **common,  # type: ignore[arg-type]
    )
    return {
        "lr": (lr_cfg, train(lr_cfg)),
        "paper": (paper_cfg, train(paper_cfg)),
    }


@pytest.fixture(scope="session")
def exported(tiny_runs: dict, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The tiny trained models exported to ONNX."""
    from srvo.sr.export import export_onnx
    from srvo.sr.train import model_from_checkpoint

    root = tmp_path_factory.mktemp("onnx")
    out = {}
    for name, (_, result) in tiny_runs.items():
        report = export_onnx(model_from_checkpoint(result.last), root / f"{name}.onnx")
        out[name] = report.path
    return out
