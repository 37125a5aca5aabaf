"""A streaming torch dataset of LR/HR training patches (imported only by training).

Each epoch visits every training frame once in a seeded random order (sharded across
DistributedDataParallel ranks and DataLoader workers); a visit picks an LR size and a noise
density, degrades the frame as :mod:`srvo.sr.pairs` does (antialiased bicubic, 8-bit rounding,
salt-and-pepper from the data layer) with fresh noise, and cuts ``patches_per_frame`` aligned
patch pairs, which pass through a shuffle buffer.

- ``input_kind="hr"``: the input patch is cut from the whole frame's bicubic upsampling
  (:func:`srvo.sr.baselines.bicubic_upsample`, as at inference), at any offset.
- ``input_kind="lr"``: the input is the LR patch. With scale ``num/den`` the HR patch side must
  be a multiple of ``num`` and the offsets are multiples of ``num`` (HR) and ``den`` (LR), so
  the pair is exactly aligned (44×44 HR ↔ 20×20 LR at 11/5, 12×12 at 11/3).

Clean HR and LR frames are cached in memory (the degradation's deterministic part); only the
noise and the patch positions change between epochs.

With ``PatchConfig.degradations`` set (an :class:`srvo.sr.augment.AugmentConfig`), every patch
instead gets its own degradation drawn from the stream's seeded generator
(:func:`srvo.sr.augment.draw_degradation`: reduction kernel, blur, sensor noise, JPEG,
exposure/gamma, impulse density, flips/rotations): an HR crop with a margin of one scale block
on each side is degraded as a whole and the aligned centres are cut, so kernels and blurs see
real context. ``photos`` (e.g. :func:`srvo.sr.augment.package_photos`) join the frames as extra
content, each visited ``photo_repeat`` times per epoch.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from numpy.typing import NDArray
from torch.utils.data import IterableDataset, get_worker_info

from srvo.data.degrade import salt_and_pepper
from srvo.data.sequence import Sequence
from srvo.sr.augment import AugmentConfig, degrade_patch, draw_degradation
from srvo.sr.baselines import bicubic_upsample
from srvo.sr.pairs import HR_SIZE, LR_SIZES, PAPER_NOISE, downscale, hr_frame, scale_of

__all__ = ["PatchConfig", "PatchStream"]


@dataclass(frozen=True)
class PatchConfig:
    """How training patches are made.

    Attributes:
        input_kind: ``"hr"`` (bicubic-upsampled input) or ``"lr"``.
        lr_sizes: LR ``(width, height)`` sizes, one drawn per frame visit (one size for ``"lr"``).
        hr_size: HR ``(width, height)``.
        patch: HR patch side (44 in the paper).
        patches_per_frame: Patches cut per frame visit.
        noise: Salt-and-pepper fraction, used when ``noise_range`` is ``None``.
        noise_range: ``(low, high)``: draw the fraction uniformly per visit.
        augment: Random flips and transposes (the same on input and target).
        shuffle_buffer: Patches held for shuffling.
        degradations: Per-patch random degradations (``None``: the paper's, per frame).
    """

    input_kind: str = "hr"
    lr_sizes: tuple[tuple[int, int], ...] = LR_SIZES
    hr_size: tuple[int, int] = HR_SIZE
    patch: int = 44
    patches_per_frame: int = 32
    noise: float = PAPER_NOISE
    noise_range: tuple[float, float] | None = None
    augment: bool = True
    shuffle_buffer: int = 1024
    degradations: AugmentConfig | None = None

    def validate(self) -> None:
        """Raises ``ValueError`` on inconsistent settings."""
        if self.input_kind not in ("hr", "lr"):
            raise ValueError(f"input_kind must be 'hr' or 'lr', got {self.input_kind!r}")
        if not self.lr_sizes:
            raise ValueError("need at least one LR size")
        if self.patch < 4 or self.patch > min(self.hr_size):
            raise ValueError(f"patch {self.patch} does not fit the HR size {self.hr_size}")
        if self.patches_per_frame < 1:
            raise ValueError("patches_per_frame must be at least 1")
        if self.input_kind == "lr":
            if len(self.lr_sizes) != 1:
                raise ValueError(f"an 'lr' model trains at one LR size, got {self.lr_sizes}")
            num = scale_of(self.lr_sizes[0], self.hr_size).numerator
            if self.patch % num:
                raise ValueError(
                    f"HR patch {self.patch} must be a multiple of {num} at scale "
                    f"{scale_of(self.lr_sizes[0], self.hr_size)}"
                )
        for size in self.lr_sizes:
            scale_of(size, self.hr_size)
        if self.degradations is not None:
            self.degradations.validate()
        lo, hi = self.noise_range if self.noise_range is not None else (self.noise, self.noise)
        if not 0.0 <= lo <= hi <= 1.0:
            raise ValueError(f"noise must satisfy 0 <= low <= high <= 1, got {(lo, hi)}")


@dataclass
class _Cache:
    hr: dict[tuple[int, int], NDArray[np.uint8]] = field(default_factory=dict)
    lr: dict[tuple[int, int, tuple[int, int]], NDArray[np.uint8]] = field(default_factory=dict)


class PatchStream(IterableDataset[tuple[torch.Tensor, torch.Tensor]]):
    """Streams ``(input, target)`` patch pairs, float32 ``(1, p, p)`` tensors on ``[0, 1]``.

    Args:
        sequences: Training sequence folders.
        config: Patch settings.
        seed: Seeds frame order, noise, positions and augmentation.
        rank: This process's DistributedDataParallel rank.
        world_size: Number of ranks (each sees a disjoint share of the frames).
        photos: Extra grey uint8 images (any size at least the HR patch plus margin).
        photo_repeat: Visits of each photo per epoch.
    """

    def __init__(
        self,
        sequences: list[Path],
        config: PatchConfig,
        *,
        seed: int = 0,
        rank: int = 0,
        world_size: int = 1,
        photos: dict[str, NDArray[np.uint8]] | None = None,
        photo_repeat: int = 4,
    ) -> None:
        super().__init__()
        config.validate()
        if not sequences and not photos:
            raise ValueError("no training sequences")
        self.config = config
        self.seed = seed
        self.rank = rank
        self.world_size = world_size
        self.epoch = 0
        self._paths = [Path(p) for p in sequences]
        self._frames: list[tuple[int, int]] = []
        for s, path in enumerate(self._paths):
            seq = Sequence(path)
            self._frames += [(s, i) for i in range(len(seq))]
            seq.close()
        self._photos = [np.asarray(v, np.uint8) for _, v in sorted((photos or {}).items())]
        if self._photos and config.degradations is None:
            raise ValueError("photos need per-patch degradations (PatchConfig.degradations)")
        for k in range(len(self._photos)):
            self._frames += [(-1 - k, r) for r in range(photo_repeat)]
        self._cache = _Cache()
        self._open: dict[int, Sequence] = {}

    @property
    def frames(self) -> int:
        """Training frames over all ranks."""
        return len(self._frames)

    def __len__(self) -> int:
        """Patches this rank yields per epoch (the same on every rank)."""
        return len(self._frames) // self.world_size * self.config.patches_per_frame

    def set_epoch(self, epoch: int) -> None:
        """Selects the epoch's frame order and noise (call before iterating)."""
        self.epoch = epoch

    def _hr(self, s: int, i: int) -> NDArray[np.uint8]:
        if s < 0:
            return self._photos[-1 - s]
        key = (s, i)
        if key not in self._cache.hr:
            if s not in self._open:
                self._open[s] = Sequence(self._paths[s])
            self._cache.hr[key] = hr_frame(self._open[s], i, self.config.hr_size)
        return self._cache.hr[key]

    def _lr_clean(self, s: int, i: int, size: tuple[int, int]) -> NDArray[np.uint8]:
        key = (s, i, size)
        if key not in self._cache.lr:
            self._cache.lr[key] = downscale(self._hr(s, i), size)
        return self._cache.lr[key]

    def _degraded_pairs(
        self, s: int, i: int, rng: np.random.Generator
    ) -> Iterator[tuple[NDArray[np.float32], NDArray[np.float32]]]:
        cfg = self.config
        assert cfg.degradations is not None
        size = cfg.lr_sizes[int(rng.integers(len(cfg.lr_sizes)))]
        scale = scale_of(size, cfg.hr_size)
        num, den = scale.numerator, scale.denominator
        p = cfg.patch
        # HR crop with one scale block of margin per side, a whole number of blocks for "lr"
        blocks = -(-p // num) + 2
        side = blocks * num
        lside = blocks * den
        frame = self._hr(s, i)
        big_h, big_w = frame.shape
        if big_h < side or big_w < side:
            return
        hr_all = frame.astype(np.float32) / np.float32(255.0)
        for _ in range(cfg.patches_per_frame):
            t, left = int(rng.integers(big_h - side + 1)), int(rng.integers(big_w - side + 1))
            d = draw_degradation(cfg.degradations, rng)
            lr8, target = degrade_patch(
                hr_all[t : t + side, left : left + side], (lside, lside), d, rng
            )
            if cfg.input_kind == "hr":
                up = bicubic_upsample(lr8, side, side)
                o = (side - p) // 2
                yield up[o : o + p, o : o + p], target[o : o + p, o : o + p]
            else:
                lp = p * den // num
                lrf = lr8.astype(np.float32) / np.float32(255.0)
                yield (
                    lrf[den : den + lp, den : den + lp],
                    target[num : num + p, num : num + p],
                )

    def _pairs(
        self, s: int, i: int, rng: np.random.Generator
    ) -> Iterator[tuple[NDArray[np.float32], NDArray[np.float32]]]:
        cfg = self.config
        if cfg.degradations is not None:
            yield from self._degraded_pairs(s, i, rng)
            return
        size = cfg.lr_sizes[int(rng.integers(len(cfg.lr_sizes)))]
        lo, hi = cfg.noise_range if cfg.noise_range is not None else (cfg.noise, cfg.noise)
        noise = float(rng.uniform(lo, hi)) if hi > lo else lo
        hr = self._hr(s, i).astype(np.float32) / np.float32(255.0)
        lr = self._lr_clean(s, i, size)
        if noise > 0:
            lr, _ = salt_and_pepper(lr, noise, rng)
        p = cfg.patch
        big_h, big_w = hr.shape
        if cfg.input_kind == "hr":
            up = bicubic_upsample(lr, big_w, big_h)
            for _ in range(cfg.patches_per_frame):
                t, left = int(rng.integers(big_h - p + 1)), int(rng.integers(big_w - p + 1))
                yield up[t : t + p, left : left + p], hr[t : t + p, left : left + p]
        else:
            scale = scale_of(size, cfg.hr_size)
            num, den = scale.numerator, scale.denominator
            lp = p * den // num
            lrf = lr.astype(np.float32) / np.float32(255.0)
            for _ in range(cfg.patches_per_frame):
                ky, kx = (
                    int(rng.integers((big_h - p) // num + 1)),
                    int(rng.integers((big_w - p) // num + 1)),
                )
                yield (
                    lrf[ky * den : ky * den + lp, kx * den : kx * den + lp],
                    hr[ky * num : ky * num + p, kx * num : kx * num + p],
                )

    @staticmethod
    def _augment(
        a: NDArray[np.float32], b: NDArray[np.float32], rng: np.random.Generator
    ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        code = int(rng.integers(8))
        if code & 1:
            a, b = a[:, ::-1], b[:, ::-1]
        if code & 2:
            a, b = a[::-1, :], b[::-1, :]
        if code & 4:
            a, b = a.T, b.T
        return a, b

    def __iter__(self) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        info = get_worker_info()
        worker, workers = (info.id, info.num_workers) if info is not None else (0, 1)
        order = np.random.default_rng([self.seed, self.epoch]).permutation(len(self._frames))
        order = order[: len(order) - len(order) % self.world_size]  # equal shares: DDP in step
        mine = order[self.rank :: self.world_size][worker::workers]
        rng = np.random.default_rng([self.seed, self.epoch, self.rank, worker, 1])
        buffer: list[tuple[NDArray[np.float32], NDArray[np.float32]]] = []
        cap = max(1, self.config.shuffle_buffer)

        def emit(
            pair: tuple[NDArray[np.float32], NDArray[np.float32]],
        ) -> tuple[torch.Tensor, torch.Tensor]:
            per_patch = self.config.degradations is not None  # oriented in degrade_patch
            a, b = self._augment(*pair, rng) if self.config.augment and not per_patch else pair
            return (
                torch.from_numpy(np.ascontiguousarray(a)[None]),
                torch.from_numpy(np.ascontiguousarray(b)[None]),
            )

        for k in mine:
            s, i = self._frames[int(k)]
            for pair in self._pairs(s, i, rng):
                if len(buffer) < cap:
                    buffer.append(pair)
                    continue
                j = int(rng.integers(cap))
                buffer[j], pair = pair, buffer[j]
                yield emit(pair)
        rng.shuffle(buffer)
        for pair in buffer:
            yield emit(pair)
