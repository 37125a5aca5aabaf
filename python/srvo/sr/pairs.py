"""LR/HR pairs from sequence folders, with the data layer's degradations (numpy only).

HR is the frame at the output size (704×528 by default; other sizes are centre-cropped and
resampled by :func:`srvo.data.degrade.plan_resize`). LR is HR resampled to the low-resolution
size with the data layer's antialiased bicubic (:func:`srvo.data.degrade.plan_resize`), rounded
to 8 bits, plus the data layer's salt-and-pepper noise
(:func:`srvo.data.degrade.salt_and_pepper`, exactly ``round(p·H·W)`` pixels): the ``paper``
camera preset of ``srvo degrade``. Evaluation noise comes from ``default_rng([seed, index])``.

The split is by sequence, never by frame: sequences are sorted by folder name and every
``holdout_every``-th one (1-based: 5, 10, …, as the paper) is held out for testing;
:func:`split_train_val_test` also sets the one before each test sequence (4, 9, …) aside for
validation (checkpoint selection), so no sequence is in two splits and test sequences are
never looked at while training.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from srvo.data.degrade import plan_resize, salt_and_pepper
from srvo.data.sequence import Sequence

__all__ = [
    "HR_SIZE",
    "LR_SIZES",
    "PAPER_NOISE",
    "FramePair",
    "Split",
    "degrade_lr",
    "downscale",
    "find_sequences",
    "hr_frame",
    "iter_photo_pairs",
    "iter_test_pairs",
    "scale_of",
    "split_sequences",
    "split_train_val_test",
]

HR_SIZE = (704, 528)
"""The paper's output size, ``(width, height)``."""
LR_SIZES = ((320, 240), (192, 144))
"""The paper's two low-resolution sizes, ``(width, height)``."""
PAPER_NOISE = 0.004
"""The paper's salt-and-pepper fraction."""


def scale_of(lr_size: tuple[int, int], hr_size: tuple[int, int] = HR_SIZE) -> Fraction:
    """The exact scale factor ``hr/lr`` (``11/5`` for 320×240, ``11/3`` for 192×144).

    Raises:
        ValueError: The two axes have different factors.
    """
    sx, sy = Fraction(hr_size[0], lr_size[0]), Fraction(hr_size[1], lr_size[1])
    if sx != sy:
        raise ValueError(f"{lr_size} -> {hr_size} scales the axes differently ({sx} vs {sy})")
    return sx


def find_sequences(root: str | Path) -> list[Path]:
    """Sequence folders (those with a ``times.txt``) at or directly below ``root``, sorted.

    Raises:
        FileNotFoundError: ``root`` does not exist or holds no sequence.
    """
    root = Path(root)
    if not root.exists():
        raise FileNotFoundError(f"no such sequence folder: {root}")
    if (root / "times.txt").exists():
        return [root]
    found = sorted(p for p in root.iterdir() if (p / "times.txt").exists())
    if not found:
        raise FileNotFoundError(f"no sequence (a folder with times.txt) in {root}")
    return found


def split_sequences(sequences: list[Path], holdout_every: int = 5) -> tuple[list[Path], list[Path]]:
    """Splits by sequence: every ``holdout_every``-th (1-based) is a test sequence.

    With fewer than ``holdout_every`` sequences the last one is held out, so there is always
    a test sequence when there are two or more.

    Returns:
        ``(train, test)``.

    Raises:
        ValueError: ``holdout_every`` < 1.
    """
    if holdout_every < 1:
        raise ValueError(f"holdout_every must be >= 1, got {holdout_every}")
    ordered = sorted(sequences)
    test = [s for i, s in enumerate(ordered, 1) if i % holdout_every == 0]
    if not test and len(ordered) > 1:
        test = [ordered[-1]]
    train = [s for s in ordered if s not in test]
    return train, test


@dataclass(frozen=True)
class Split:
    """Sequences split three ways by :func:`split_train_val_test` (disjoint, each sorted).

    Attributes:
        train: Sequences to train on.
        val: Sequences for checkpoint selection (may be empty: then the last epoch is kept).
        test: Held-out sequences, only for the final evaluation.
    """

    train: list[Path]
    val: list[Path]
    test: list[Path]

    def to_dict(self) -> dict[str, list[str]]:
        """Folder names per split (for checkpoints and model cards)."""
        return {k: [p.name for p in getattr(self, k)] for k in ("train", "val", "test")}


def split_train_val_test(sequences: list[Path], holdout_every: int = 5) -> Split:
    """Splits by sequence into train, validation and test; see the module docstring.

    Test sequences are those of :func:`split_sequences`. Validation: the sequence just before
    each test sequence (1-based ``i % holdout_every == holdout_every - 1``). With fewer
    sequences than that needs, the last non-test sequence validates if at least one other is
    left to train on; otherwise there is no validation split.

    Raises:
        ValueError: ``holdout_every`` below 3 (train, val and test need a sequence each).
    """
    if holdout_every < 3:
        raise ValueError(f"holdout_every must be at least 3, got {holdout_every}")
    rest, test = split_sequences(sequences, holdout_every)
    val = [s for i, s in enumerate(sorted(sequences), 1) if i % holdout_every == holdout_every - 1]
    val = [s for s in val if s not in test]
    if not val and len(rest) >= 2:
        val = [rest[-1]]
    train = [s for s in rest if s not in val]
    return Split(train, val, test)


def hr_frame(seq: Sequence, index: int, hr_size: tuple[int, int] = HR_SIZE) -> NDArray[np.uint8]:
    """Frame ``index`` of ``seq`` at the HR size (as stored when it already has that size)."""
    raw = seq.frame(index)
    if raw.shape == (hr_size[1], hr_size[0]):
        return raw
    cam = seq.calibration.camera
    plan = plan_resize(cam.width, cam.height, *hr_size)
    return np.clip(np.rint(plan.apply(raw)), 0, 255).astype(np.uint8)


@dataclass(frozen=True)
class FramePair:
    """One held-out frame: the noisy LR input and the HR ground truth (both uint8).

    Attributes:
        sequence: Sequence folder name.
        index: Frame index.
        lr: Noisy low-resolution frame ``(h, w)``.
        hr: Ground truth ``(H, W)``.
    """

    sequence: str
    index: int
    lr: NDArray[np.uint8]
    hr: NDArray[np.uint8]


def downscale(hr: NDArray[np.uint8], lr_size: tuple[int, int]) -> NDArray[np.uint8]:
    """``hr`` resampled to ``lr_size`` (antialiased bicubic, centre crop) and rounded to uint8."""
    h, w = hr.shape
    plan = plan_resize(w, h, *lr_size)
    return np.clip(np.rint(plan.apply(hr)), 0, 255).astype(np.uint8)


def degrade_lr(
    hr: NDArray[np.uint8],
    lr_size: tuple[int, int],
    *,
    noise: float = PAPER_NOISE,
    seed: int = 0,
    index: int = 0,
    kernel: str = "bicubic_aa",
) -> NDArray[np.uint8]:
    """The degraded LR frame for ``hr``, noise from ``default_rng([seed, index])``.

    ``kernel`` is the reduction (:data:`srvo.sr.augment.KERNELS`): the paper's antialiased
    bicubic by default; ``"area"`` (pixel integration, what a low-resolution sensor does) or
    ``"decimate"`` (plain cubic, aliased) test how a model copes with another camera.
    """
    if kernel == "bicubic_aa":
        lr = downscale(hr, lr_size)
    else:
        from srvo.sr.augment import reduce

        reduced = reduce(hr.astype(np.float32) / np.float32(255.0), *lr_size, kernel)
        lr = np.clip(np.rint(reduced * 255.0), 0, 255).astype(np.uint8)
    if noise > 0:
        lr, _ = salt_and_pepper(lr, noise, np.random.default_rng([seed, index]))
    return lr


def iter_test_pairs(
    sequences: list[Path],
    lr_size: tuple[int, int],
    *,
    hr_size: tuple[int, int] = HR_SIZE,
    noise: float = PAPER_NOISE,
    seed: int = 0,
    frames_per_sequence: int | None = None,
    kernel: str = "bicubic_aa",
) -> Iterator[FramePair]:
    """Deterministic LR/HR pairs for evaluation (noise from ``default_rng([seed, index])``).

    Args:
        sequences: Sequence folders.
        lr_size: ``(width, height)`` of the LR frames.
        hr_size: ``(width, height)`` of the ground truth.
        noise: Salt-and-pepper fraction.
        seed: Noise seed.
        frames_per_sequence: Use this many frames spread evenly over each sequence (all if
            ``None``).
        kernel: Reduction kernel (see :func:`degrade_lr`).
    """
    for root in sequences:
        seq = Sequence(root)
        try:
            n = len(seq)
            if frames_per_sequence is None or frames_per_sequence >= n:
                indices = list(range(n))
            else:
                indices = sorted({int(i) for i in np.linspace(0, n - 1, frames_per_sequence)})
            for i in indices:
                hr = hr_frame(seq, i, hr_size)
                lr = degrade_lr(hr, lr_size, noise=noise, seed=seed, index=i, kernel=kernel)
                yield FramePair(Path(root).name, i, lr, hr)
        finally:
            seq.close()


def iter_photo_pairs(
    scale: Fraction,
    *,
    noise: float = PAPER_NOISE,
    seed: int = 0,
    kernel: str = "bicubic_aa",
    names: tuple[str, ...] | None = None,
) -> Iterator[FramePair]:
    """LR/HR pairs from real photographs no shipped model trains on (the held-out set).

    Each photo (default :data:`srvo.sr.augment.HELD_OUT_PHOTOS`, from the installed packages) is
    centre cropped to whole multiples of ``scale.numerator`` on both sides, so the LR size is
    exact at ``scale``, and degraded like the test renders (:func:`degrade_lr`; noise from
    ``default_rng([seed, k])`` for the k-th photo).
    """
    from srvo.sr.augment import package_photos

    photos = package_photos(names, held_out=names is None)
    num, den = scale.numerator, scale.denominator
    for k, (name, image) in enumerate(sorted(photos.items())):
        h, w = image.shape
        hh, ww = h // num * num, w // num * num
        if hh == 0 or ww == 0:
            continue
        top, left = (h - hh) // 2, (w - ww) // 2
        hr = np.ascontiguousarray(image[top : top + hh, left : left + ww])
        lr_size = (ww * den // num, hh * den // num)
        lr = degrade_lr(hr, lr_size, noise=noise, seed=seed, index=k, kernel=kernel)
        yield FramePair(name, k, lr, hr)
