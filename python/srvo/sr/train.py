"""Training (``srvo train``): Adam, L2 (or L1), step decay, checkpoints, resume, DDP.

The defaults are the paper's (§4.1.1): 44×44 patches, Adam with lr 1e-4 divided by 10 every
10 epochs, L2 loss, batch 32 / 4 / 8 for SRCNN / VDSR / the proposed network (8 for ours).
An epoch is one pass over the training frames with ``patches_per_frame`` fresh patch pairs
each (see :mod:`srvo.sr.dataset`). The split is by sequence into train, validation and test
(:func:`srvo.sr.pairs.split_train_val_test`: every fifth sequence is test, the one before it
validation); training never reads a test sequence.

Each epoch ends with a validation on the validation sequences (full frames, fp32, clipped and
rounded, PSNR with ``shave = ceil(scale)``), and rank 0 writes ``last.pt`` (and ``best.pt`` when
validation PSNR improved; until a validation happens, every epoch) plus ``history.json`` and
``split.json`` to the run folder. ``resume`` continues from a
``last.pt`` with the optimiser, scheduler and epoch counter. Under ``torchrun`` the model is
wrapped in :class:`~torch.nn.parallel.DistributedDataParallel`; each rank trains on its own
share of the frames.
"""

from __future__ import annotations

import ast
import json
import logging
import math
import re
import shutil
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader

from srvo.outputs import MARKER, atomic_write_text, check_output, mark_output
from srvo.sr.augment import AugmentConfig, package_photos
from srvo.sr.baselines import bicubic_upsample, to_uint8
from srvo.sr.dataset import PatchConfig, PatchStream
from srvo.sr.distributed import DistInfo, all_reduce_sum, barrier, cleanup, setup
from srvo.sr.metrics import default_shave, psnr
from srvo.sr.models import SRModel, build_model
from srvo.sr.pairs import (
    HR_SIZE,
    LR_SIZES,
    find_sequences,
    iter_test_pairs,
    scale_of,
    split_train_val_test,
)

__all__ = [
    "DEFAULT_BATCH",
    "TrainConfig",
    "TrainResult",
    "load_checkpoint",
    "model_from_checkpoint",
    "parse_model_args",
    "run_model",
    "train",
]

logger = logging.getLogger(__name__)

DEFAULT_BATCH = {"srcnn": 32, "vdsr": 4, "paper": 8}
"""The paper's batch sizes; other models default to 8."""
DEGRADATIONS = ("paper", "camera")
"""Training degradations (:attr:`TrainConfig.degradations`)."""


@dataclass
class TrainConfig:
    """Everything a training run needs (stored in every checkpoint).

    Attributes:
        data: Folder of sequence folders (or one sequence).
        out: Run folder for checkpoints and ``history.json``.
        model: Registry name (:data:`srvo.sr.models.MODEL_NAMES`).
        model_kwargs: Constructor arguments.
        lr_sizes: LR ``(width, height)`` sizes (one for ``"lr"`` models; their scale follows).
        hr_size: HR ``(width, height)``.
        patch: HR patch side.
        patches_per_frame: Patches per frame visit.
        noise: Salt-and-pepper fraction.
        noise_range: Randomised fraction ``(low, high)`` instead of ``noise``.
        batch_size: ``None``: the paper's for the model (:data:`DEFAULT_BATCH`).
        epochs: Epochs to train.
        lr: Initial learning rate.
        lr_step: Divide the learning rate by ``1/lr_gamma`` every this many epochs.
        lr_gamma: Decay factor.
        loss: ``"l2"`` or ``"l1"``.
        holdout_every: Hold out every n-th sequence (1-based).
        val_frames: Validation frames per held-out sequence and LR size (0: no validation).
        val_every: Validate every this many epochs (and after the last).
        seed: Seeds weights, data order, noise and patches.
        amp: ``"none"`` or ``"bf16"`` (autocast for the forward pass; weights stay fp32).
        threads: torch intra-op threads (``None``: torch's default).
        device: ``"cpu"``, ``"cuda"`` or ``None`` (CUDA when available).
        workers: DataLoader worker processes.
        progress: Show a progress bar (tqdm, off when not a TTY).
        degradations: ``"paper"`` (the paper's: antialiased bicubic + 0.4 % salt-and-pepper,
            per frame, with ``noise``/``noise_range``) or ``"camera"`` (per-patch random
            degradations of real low-cost cameras, :class:`srvo.sr.augment.AugmentConfig`'s
            defaults: reduction kernel, blur, sensor noise, JPEG, exposure, 0–1 % impulses).
        photos: Also train on the photographs that ship with scikit-image, minus the held-out
            ones (:func:`srvo.sr.augment.package_photos`); needs ``degradations="camera"``.
        photo_repeat: Visits of each photograph per epoch.
        augment: With ``degradations="camera"``, values that replace
            :class:`srvo.sr.augment.AugmentConfig`'s defaults (e.g. ``{"blur_prob": 0.25,
            "shot": (0.0, 5e-4)}``); ranges as 2-tuples or lists.
    """

    data: str
    out: str
    model: str = "paper"
    model_kwargs: dict[str, Any] = field(default_factory=dict)
    lr_sizes: list[tuple[int, int]] = field(default_factory=lambda: list(LR_SIZES))
    hr_size: tuple[int, int] = HR_SIZE
    patch: int = 44
    patches_per_frame: int = 32
    noise: float = 0.004
    noise_range: tuple[float, float] | None = None
    batch_size: int | None = None
    epochs: int = 40
    lr: float = 1e-4
    lr_step: int = 10
    lr_gamma: float = 0.1
    loss: str = "l2"
    holdout_every: int = 5
    val_frames: int = 2
    val_every: int = 1
    seed: int = 0
    amp: str = "none"
    threads: int | None = None
    device: str | None = None
    workers: int = 0
    progress: bool = True
    degradations: str = "paper"
    photos: bool = False
    photo_repeat: int = 4
    augment: dict[str, Any] = field(default_factory=dict)

    def augment_config(self) -> AugmentConfig | None:
        """The per-patch degradations (``None`` for the paper's).

        Raises:
            ValueError: An ``augment`` key that is not an :class:`AugmentConfig` field, or a
                value out of range.
        """
        if self.degradations != "camera":
            return None
        names = {f.name for f in fields(AugmentConfig)}
        unknown = sorted(set(self.augment) - names)
        if unknown:
            raise ValueError(f"unknown augment keys {unknown}; expected some of {sorted(names)}")
        values: dict[str, Any] = {
            k: tuple(v) if isinstance(v, list | tuple) else v for k, v in self.augment.items()
        }
        try:
            config = AugmentConfig(**values)
        except TypeError as error:
            raise ValueError(f"bad augment values {self.augment}: {error}") from error
        config.validate()
        return config

    @property
    def batch(self) -> int:
        """The batch size in use."""
        if self.batch_size is not None:
            return self.batch_size
        return DEFAULT_BATCH.get(self.model, 8)

    def to_dict(self) -> dict[str, Any]:
        """Plain types only (lists for tuples), for checkpoints and JSON."""
        d = asdict(self)
        d["lr_sizes"] = [list(s) for s in self.lr_sizes]
        d["hr_size"] = list(self.hr_size)
        d["noise_range"] = list(self.noise_range) if self.noise_range is not None else None
        d["augment"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.augment.items()}
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        """Inverse of :meth:`to_dict` (unknown keys are rejected).

        Raises:
            ValueError: Unknown keys.
        """
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown training options: {sorted(unknown)}")
        d = dict(d)
        if "lr_sizes" in d:
            d["lr_sizes"] = [(int(w), int(h)) for w, h in d["lr_sizes"]]
        if "hr_size" in d:
            d["hr_size"] = (int(d["hr_size"][0]), int(d["hr_size"][1]))
        if d.get("noise_range") is not None:
            d["noise_range"] = (float(d["noise_range"][0]), float(d["noise_range"][1]))
        return cls(**d)

    def validate(self) -> None:
        """Raises ``ValueError`` on bad settings."""
        if self.loss not in ("l1", "l2"):
            raise ValueError(f"loss must be 'l1' or 'l2', got {self.loss!r}")
        if self.amp not in ("none", "bf16"):
            raise ValueError(f"amp must be 'none' or 'bf16', got {self.amp!r}")
        if self.epochs < 1 or self.lr_step < 1 or self.batch < 1:
            raise ValueError("epochs, lr_step and batch_size must be positive")
        if not self.lr > 0 or not math.isfinite(self.lr):
            raise ValueError(f"learning rate must be positive and finite, got {self.lr}")
        checks: list[tuple[str, bool, object]] = [
            ("holdout_every must be >= 1", self.holdout_every >= 1, self.holdout_every),
            ("val_frames must be >= 0", self.val_frames >= 0, self.val_frames),
            ("val_every must be >= 1", self.val_every >= 1, self.val_every),
            ("patch must be >= 4", self.patch >= 4, self.patch),
            ("patches_per_frame must be >= 1", self.patches_per_frame >= 1, self.patches_per_frame),
            ("noise must be in [0, 1]", 0.0 <= self.noise <= 1.0, self.noise),
            ("lr_gamma must be in (0, 1]", 0.0 < self.lr_gamma <= 1.0, self.lr_gamma),
            ("workers must be >= 0", self.workers >= 0, self.workers),
            ("threads must be >= 1", self.threads is None or self.threads >= 1, self.threads),
            ("photo_repeat must be >= 1", self.photo_repeat >= 1, self.photo_repeat),
        ]
        for message, ok, value in checks:
            if not ok:
                raise ValueError(f"{message}, got {value}")
        if self.noise_range is not None:
            low, high = self.noise_range
            if not 0.0 <= low <= high <= 1.0:
                raise ValueError(
                    f"noise_range must satisfy 0 <= LOW <= HIGH <= 1, got {low} {high}"
                )
        if self.degradations not in DEGRADATIONS:
            raise ValueError(
                f"degradations must be one of {DEGRADATIONS}, got {self.degradations!r}"
            )
        if self.photos and self.degradations != "camera":
            raise ValueError("photos need degradations='camera' (per-patch degradations)")
        if self.augment and self.degradations != "camera":
            raise ValueError("augment settings need degradations='camera'")
        self.augment_config()
        if self.device is not None and not _DEVICE_RE.fullmatch(self.device):
            raise ValueError(f"device must be 'cpu', 'cuda' or 'cuda:N', got {self.device!r}")


_DEVICE_RE = re.compile(r"cpu|cuda(:\d+)?")


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` produced.

    Attributes:
        last: Path of ``last.pt``.
        best: Path of ``best.pt`` (the last checkpoint when there is no validation).
        best_psnr: Best mean validation PSNR (NaN without validation).
        history: One dict per epoch (``epoch``, ``loss``, ``val_psnr``, ``lr``, ``seconds``,
            ``steps``).
    """

    last: Path
    best: Path
    best_psnr: float
    history: list[dict[str, float]]


def parse_model_args(items: list[str]) -> dict[str, Any]:
    """``["features=48", "scale=11/5"]`` → ``{"features": 48, "scale": "11/5"}``.

    Raises:
        ValueError: An item without ``=``.
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"model argument must be KEY=VALUE, got {item!r}")
        try:
            out[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            out[key] = value
    return out


def _build(config: TrainConfig) -> SRModel:
    kwargs = dict(config.model_kwargs)
    if config.model in ("lr", "block") and "scale" not in kwargs:
        if len(config.lr_sizes) != 1:
            raise ValueError(f"an 'lr' model needs exactly one LR size, got {config.lr_sizes}")
        s = scale_of(config.lr_sizes[0], config.hr_size)
        kwargs["scale"] = f"{s.numerator}/{s.denominator}"
    try:
        model = build_model(config.model, **kwargs)
    except TypeError as error:  # an unknown or mistyped constructor argument (--model-arg)
        raise ValueError(
            f"model {config.model!r} rejects the arguments {kwargs}: {error}"
        ) from None
    if model.input_kind == "lr":
        for size in config.lr_sizes:
            if scale_of(size, config.hr_size) != model.scale:
                raise ValueError(
                    f"model scale {model.scale} does not match LR size {size} -> {config.hr_size}"
                )
    return model


def run_model(
    model: SRModel, lr: np.ndarray[Any, Any], width: int, height: int
) -> np.ndarray[Any, Any]:
    """Runs a torch model on one uint8 LR frame (fp32, no grad); uint8 ``height × width`` out."""
    device = next(model.parameters()).device
    if model.input_kind == "hr":
        x = bicubic_upsample(lr, width, height)
    else:
        x = lr.astype(np.float32) / np.float32(255.0)
    with torch.no_grad():
        y = model(torch.from_numpy(x)[None, None].to(device))
    out = y[0, 0].float().cpu().numpy()
    if out.shape != (height, width):
        raise ValueError(f"model produced {out.shape[::-1]}, expected {width}x{height}")
    return to_uint8(out)


def _validate(model: SRModel, sequences: list[Path], config: TrainConfig) -> float:
    """Mean PSNR over the validation frames (the checkpoint selection's criterion).

    With the paper's degradations, on the paper's degradation; with ``"camera"``, averaged
    over the augmentation's reduction kernels (each with the paper's impulses), so that
    ``best.pt`` is the model that serves all of them best rather than the paper's alone.
    """
    if not sequences or config.val_frames < 1:
        return math.nan
    augment = config.augment_config()
    kernels = augment.kernels if augment is not None else ("bicubic_aa",)
    was_training = model.training
    model.eval()
    scores: list[float] = []
    for size in config.lr_sizes:
        shave = default_shave(scale_of(size, config.hr_size))
        for kernel in kernels:
            pairs = iter_test_pairs(
                sequences,
                size,
                hr_size=config.hr_size,
                noise=config.noise,
                seed=config.seed,
                frames_per_sequence=config.val_frames,
                kernel=kernel,
            )
            for pair in pairs:
                sr = run_model(model, pair.lr, config.hr_size[0], config.hr_size[1])
                scores.append(psnr(sr, pair.hr, shave=shave))
    model.train(was_training)
    return float(np.mean(scores))


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Reads a checkpoint written by :func:`train` (tensors and plain types only).

    Raises:
        FileNotFoundError: No such file.
        ValueError: Not an srvo checkpoint.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such checkpoint: {path}")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises several unrelated types for a bad file
        # torch's message advises retrying with weights_only=False, which would run arbitrary
        # code from an untrusted file: say what is wrong without that advice.
        first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        if "weights_only" in str(error):
            first = "it holds objects other than tensors and plain values (refused, not unpickled)"
        raise ValueError(f"{path}: not a readable srvo checkpoint: {first}") from None
    if not isinstance(ckpt, dict) or "arch" not in ckpt or "state_dict" not in ckpt:
        raise ValueError(f"{path}: not an srvo SR checkpoint (no 'arch'/'state_dict')")
    return ckpt


def model_from_checkpoint(path: str | Path) -> SRModel:
    """Rebuilds the model of a checkpoint with its weights, in eval mode, on the CPU."""
    ckpt = load_checkpoint(path)
    model = build_model(str(ckpt["arch"]), **dict(ckpt["kwargs"]))
    model.load_state_dict(ckpt["state_dict"])
    return model.eval()


def _init_weights(path: str | Path, model: SRModel) -> tuple[str, dict[str, torch.Tensor]]:
    """The architecture and weights to start from: a checkpoint or an exported ``.onnx``.

    Of an ONNX file's initializers, those named like the model's ``state_dict`` entries are
    its weights (the exporter keeps the names); the others are graph constants and are left
    out. A weight of another shape is an error (e.g. other ``--model-arg`` values).
    """
    if Path(path).suffix.lower() != ".onnx":
        start = load_checkpoint(path)
        return str(start["arch"]), start["state_dict"]
    from srvo.sr.export import onnx_weights

    found = onnx_weights(path)
    if found.arch != model.arch:
        return found.arch, {}  # the caller names the mismatch
    own = model.state_dict()
    weights = {k: v for k, v in found.tensors.items() if k in own}
    wrong = [
        f"{k} {tuple(v.shape)} (model: {tuple(own[k].shape)})"
        for k, v in weights.items()
        if v.shape != own[k].shape
    ]
    if wrong:
        raise ValueError(
            f"{path}: weights of other shapes than the model's: {', '.join(wrong)}; "
            f"the file was exported with {found.kwargs}"
        )
    if not weights:
        raise ValueError(f"{path}: none of its initializers is a weight of this model")
    return found.arch, weights


def _save(path: Path, model: SRModel, opt: torch.optim.Optimizer, sched: Any, **extra: Any) -> None:
    ckpt = {
        "arch": model.arch,
        "kwargs": model.kwargs,
        "input_kind": model.input_kind,
        "state_dict": model.state_dict(),
        "optimizer": opt.state_dict(),
        "scheduler": sched.state_dict(),
        **extra,
    }
    tmp = path.with_suffix(".tmp")
    torch.save(ckpt, tmp)
    tmp.replace(path)


def _loss(name: str) -> nn.Module:
    return nn.MSELoss() if name == "l2" else nn.L1Loss()


def train(
    config: TrainConfig,
    *,
    resume: str | Path | None = None,
    init: str | Path | None = None,
    overwrite: bool = False,
) -> TrainResult:
    """Trains a model; see the module docstring.

    Args:
        config: The run's settings.
        resume: A ``last.pt`` to continue from (its model must match ``config.model``).
        init: A checkpoint, or an exported ``.onnx`` file (e.g. a shipped model), whose
            weights start this run (fine-tuning): a fresh optimiser, schedule and epoch count.
            Ignored with ``resume``.
        overwrite: Delete an existing run folder (one srvo wrote) and start afresh. Without it
            (and without ``resume``) an existing run folder is refused, so its checkpoints are
            never silently replaced.

    Returns:
        Checkpoint paths, best validation PSNR and the per-epoch history (on every rank).

    Raises:
        FileNotFoundError: No data or no checkpoint to resume.
        ValueError: Bad settings or a checkpoint of another model.
        OutputExistsError: The run folder exists and neither ``resume`` nor ``overwrite`` is set.
        UnsafeOutputError: The run folder overlaps the data, or is not a folder srvo wrote.
    """
    config.validate()
    if resume is not None and overwrite:
        raise ValueError("resume and overwrite exclude each other (resuming keeps the run folder)")
    inputs = [Path(config.data)] + [Path(p) for p in (init,) if p is not None]
    if resume is None:
        check_output(config.out, inputs=inputs, overwrite=overwrite)
    info = setup(config.device)
    try:
        return _train(config, info, resume, init, overwrite)
    finally:
        cleanup(info)


def _train(
    config: TrainConfig,
    info: DistInfo,
    resume: str | Path | None,
    init: str | Path | None,
    overwrite: bool,
) -> TrainResult:
    if config.threads:
        torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    split = split_train_val_test(find_sequences(config.data), config.holdout_every)
    train_seqs, val_seqs = split.train, split.val  # the test sequences stay unseen
    if not train_seqs:
        raise ValueError(f"{config.data}: no training sequence left after the split")
    model = _build(config).to(info.device)
    opt = torch.optim.Adam(model.parameters(), lr=config.lr)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=config.lr_step, gamma=config.lr_gamma)
    history: list[dict[str, float]] = []
    start_epoch, best = 0, -math.inf
    out = Path(config.out)
    if init is not None and resume is None:
        arch, weights = _init_weights(init, model)
        if arch != model.arch:
            raise ValueError(f"{init}: a {arch!r} model, not {model.arch!r}")
        # A model that adds zero-initialised parts (BlockNet's front end) may start from one
        # without them; anything the checkpoint has that the model lacks is an error.
        missing, unexpected = model.load_state_dict(weights, strict=False)
        if unexpected:
            raise ValueError(f"{init}: weights the model does not have: {sorted(unexpected)}")
        if missing:
            logger.warning("%s has no weights for %s (left as initialised)", init, missing)
        logger.info("initialised from %s", init)
    if resume is not None:
        ckpt = load_checkpoint(resume)
        if ckpt["arch"] != model.arch:
            raise ValueError(f"{resume}: a {ckpt['arch']!r} checkpoint, not {model.arch!r}")
        model.load_state_dict(ckpt["state_dict"])
        opt.load_state_dict(ckpt["optimizer"])
        sched.load_state_dict(ckpt["scheduler"])
        start_epoch = int(ckpt["epoch"]) + 1
        history = list(ckpt.get("history", []))
        best = float(ckpt.get("best_psnr", -math.inf))
        logger.info("resumed %s at epoch %d", resume, start_epoch)
    if info.is_main:
        if resume is None:
            check_output(out, inputs=[Path(config.data)], overwrite=overwrite)
            if out.exists():
                shutil.rmtree(out)  # check_output: srvo wrote it (or it is empty)
        out.mkdir(parents=True, exist_ok=True)
        (out / "split.json").write_text(json.dumps(split.to_dict(), indent=1) + "\n")
        if not (out / MARKER).exists():
            mark_output(out, "train-run")
    patch_cfg = PatchConfig(
        input_kind=model.input_kind,
        lr_sizes=tuple(config.lr_sizes),
        hr_size=config.hr_size,
        patch=config.patch,
        patches_per_frame=config.patches_per_frame,
        noise=config.noise,
        noise_range=config.noise_range,
        degradations=config.augment_config(),
    )
    photos = package_photos() if config.photos else None
    if photos is not None:
        logger.info("training photographs: %s", ", ".join(sorted(photos)))
    stream = PatchStream(
        train_seqs,
        patch_cfg,
        seed=config.seed,
        rank=info.rank,
        world_size=info.world_size,
        photos=photos,
        photo_repeat=config.photo_repeat,
    )
    loader = DataLoader(stream, batch_size=config.batch, num_workers=config.workers, drop_last=True)
    net: nn.Module = model
    if info.distributed:
        net = DistributedDataParallel(
            model, device_ids=[info.device] if info.device.type == "cuda" else None
        )
    criterion = _loss(config.loss)
    steps = len(stream) // config.batch
    if steps < 1:
        raise ValueError(
            f"an epoch has {len(stream)} patches per rank, fewer than one batch of {config.batch}"
        )
    from tqdm import tqdm  # type: ignore[import-untyped]  # only training needs it

    last, best_path = out / "last.pt", out / "best.pt"
    for epoch in range(start_epoch, config.epochs):
        stream.set_epoch(epoch)
        net.train()
        t0 = time.perf_counter()
        total, count = torch.zeros((), dtype=torch.float64), 0
        bar = tqdm(
            total=steps,
            desc=f"epoch {epoch + 1}/{config.epochs}",
            unit="batch",
            disable=None if (config.progress and info.is_main) else True,
            leave=False,
        )
        for step, (x, y) in enumerate(loader):
            if step >= steps:  # equal step counts on every rank
                break
            x, y = x.to(info.device), y.to(info.device)
            with torch.autocast(
                info.device.type, dtype=torch.bfloat16, enabled=config.amp == "bf16"
            ):
                pred = net(x)
            loss = criterion(pred.float(), y)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += loss.detach().double().cpu()
            count += 1
            bar.update(1)
            bar.set_postfix(loss=f"{loss.item():.3g}")
        bar.close()
        if info.distributed:
            stats = torch.stack([total, torch.tensor(float(count), dtype=torch.float64)])
            all_reduce_sum(info, stats)
            total, count = stats[0], int(stats[1].item())
        mean_loss = float(total) / max(count, 1)
        lr_now = float(opt.param_groups[0]["lr"])
        sched.step()
        due = (epoch + 1) % max(1, config.val_every) == 0 or epoch + 1 == config.epochs
        val = _validate(model, val_seqs, config) if info.is_main and due else math.nan
        row = {
            "epoch": float(epoch + 1),
            "loss": mean_loss,
            "val_psnr": val,
            "lr": lr_now,
            "seconds": time.perf_counter() - t0,
            "steps": float(count),
        }
        history.append(row)
        improved = not math.isnan(val) and val > best
        if improved:
            best = val
        if info.is_main:
            extra = {
                "epoch": epoch,
                "history": history,
                "best_psnr": best,
                "config": config.to_dict(),
                "val_psnr": val,
            }
            _save(last, model, opt, sched, **extra)
            if improved or (math.isnan(val) and best == -math.inf):
                _save(best_path, model, opt, sched, **extra)
            atomic_write_text(out / "history.json", json.dumps(history, indent=1) + "\n")
            msg = f"epoch {epoch + 1}/{config.epochs} loss {mean_loss:.3g} val PSNR {val:.3f} dB"
            logger.info("%s (lr %.1e, %.1f s)", msg, lr_now, row["seconds"])
            if config.progress:
                tqdm.write(msg)
        barrier(info)
    return TrainResult(last, best_path, best if best > -math.inf else math.nan, history)
