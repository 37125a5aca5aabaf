"""Training protocol: the three-way split by sequence and the per-patch degradations."""

from __future__ import annotations

from dataclasses import replace
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from srvo.data import textures
from srvo.sr.augment import (
    HELD_OUT_PHOTOS,
    KERNELS,
    PHOTOS,
    UNTRAINED_PHOTOS,
    AugmentConfig,
    Degradation,
    degrade_patch,
    draw_degradation,
    package_photos,
    reduce,
)
from srvo.sr.pairs import degrade_lr, iter_photo_pairs, split_sequences, split_train_val_test


@pytest.mark.parametrize("count", [1, 2, 3, 4, 5, 6, 9, 15, 23])
def test_no_sequence_in_two_splits(count: int) -> None:
    seqs = [Path(f"seq_{i:02d}") for i in range(count, 0, -1)]  # unsorted on purpose
    split = split_train_val_test(seqs)
    parts = [set(split.train), set(split.val), set(split.test)]
    assert sum(len(p) for p in parts) == count  # disjoint ...
    assert set().union(*parts) == set(seqs)  # ... and complete
    assert split.test == split_sequences(seqs)[1]  # the test set did not move
    if count >= 3:
        assert split.train and split.val and split.test


def test_split_rule_for_fifteen_sequences() -> None:
    seqs = [Path(f"seq_{i:02d}") for i in range(1, 16)]
    split = split_train_val_test(seqs)
    assert [p.name for p in split.test] == ["seq_05", "seq_10", "seq_15"]
    assert [p.name for p in split.val] == ["seq_04", "seq_09", "seq_14"]
    assert len(split.train) == 9
    assert split.to_dict()["val"] == ["seq_04", "seq_09", "seq_14"]
    with pytest.raises(ValueError, match="at least 3"):
        split_train_val_test(seqs, holdout_every=2)


def _texture(side: int = 66, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:side, 0:side].astype(np.float32)
    img = 0.5 + 0.3 * np.sin(xx / 2.1) * np.cos(yy / 3.3) + 0.05 * rng.standard_normal((side, side))
    return np.clip(img, 0, 1).astype(np.float32)


def test_augmentation_is_deterministic_per_seed() -> None:
    cfg = AugmentConfig()
    hr = _texture()

    def run(seed: int) -> list[tuple[Degradation, bytes, bytes]]:
        rng = np.random.default_rng(seed)
        out = []
        for _ in range(12):
            d = draw_degradation(cfg, rng)
            lr, target = degrade_patch(hr, (30, 30), d, rng)
            out.append((d, lr.tobytes(), target.tobytes()))
        return out

    a, b, c = run(7), run(7), run(8)
    assert a == b  # same seed: same parameters and the same bytes
    assert [x[0] for x in a] != [x[0] for x in c]
    assert [x[1] for x in a] != [x[1] for x in c]


def test_draws_cover_the_ranges() -> None:
    cfg = AugmentConfig()
    rng = np.random.default_rng(0)
    draws = [draw_degradation(cfg, rng) for _ in range(400)]
    assert {d.kernel for d in draws} == set(KERNELS)
    assert {d.blur for d in draws} == {"none", "gaussian", "defocus"}
    assert {d.orientation for d in draws} == set(range(8))
    densities = np.array([d.impulses for d in draws])
    assert densities.min() >= 0 and densities.max() <= 0.01 and densities.max() > 0.009
    assert any(d.jpeg_quality is not None for d in draws)
    assert any(d.jpeg_quality is None for d in draws)
    assert any(d.gamma != 1.0 for d in draws) and any(d.shot > 0 for d in draws)
    plain = AugmentConfig(kernels=("area",), blur_prob=0, noise_prob=0, jpeg_prob=0,
                          photometric_prob=0, orient=False)  # fmt: skip
    d = draw_degradation(plain, rng)
    assert (d.kernel, d.blur, d.shot, d.jpeg_quality, d.gain, d.orientation) == (
        "area",
        "none",
        0.0,
        None,
        1.0,
        0,
    )


def test_kernels_differ_as_cameras_do() -> None:
    # a fine grating just above the LR Nyquist: antialiased kernels suppress it, decimation aliases
    xx = np.arange(110, dtype=np.float32)
    grating = np.tile(0.5 + 0.4 * np.sin(2 * np.pi * xx / 3.0), (110, 1)).astype(np.float32)
    energy = {k: float(reduce(grating, 50, 50, k).std()) for k in KERNELS}
    assert energy["decimate"] > 3 * energy["bicubic_aa"]
    assert energy["decimate"] > 3 * energy["area"]
    flat = np.full((66, 66), 0.25, np.float32)
    for k in KERNELS:  # every kernel keeps a flat field flat
        np.testing.assert_allclose(reduce(flat, 30, 30, k), 0.25, atol=1e-5)


def test_degrade_patch_stages() -> None:
    hr = _texture()
    rng = np.random.default_rng(1)
    clean = Degradation(impulses=0.0)
    lr, target = degrade_patch(hr, (30, 30), clean, rng)
    assert lr.shape == (30, 30) and lr.dtype == np.uint8
    np.testing.assert_array_equal(target, hr)
    noisy, _ = degrade_patch(hr, (30, 30), replace(clean, impulses=0.01), rng)
    assert int((noisy != lr).sum()) <= round(0.01 * 900)
    assert int(((noisy == 0) | (noisy == 255)).sum()) >= round(0.01 * 900)
    flipped_lr, flipped = degrade_patch(hr, (30, 30), replace(clean, orientation=1), rng)
    np.testing.assert_array_equal(flipped, hr[:, ::-1])  # the target is oriented too
    np.testing.assert_array_equal(flipped_lr, lr[:, ::-1])
    dark, dark_target = degrade_patch(hr, (30, 30), replace(clean, gain=0.5), rng)
    np.testing.assert_allclose(dark_target, hr * 0.5, atol=1e-6)
    assert abs(float(dark.mean()) - 0.5 * float(lr.mean())) < 1.0
    blurred, _ = degrade_patch(hr, (30, 30), replace(clean, blur="defocus", blur_width=2.0), rng)
    assert float(blurred.std()) < float(lr.std())
    jpeg, _ = degrade_patch(hr, (30, 30), replace(clean, jpeg_quality=30), rng)
    assert 0 < float(np.abs(jpeg.astype(int) - lr).mean()) < 10


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="kernels"):
        AugmentConfig(kernels=("nearest",)).validate()
    with pytest.raises(ValueError, match="blur_prob"):
        AugmentConfig(blur_prob=1.5).validate()
    with pytest.raises(ValueError, match="impulse_max"):
        AugmentConfig(impulse_max=2).validate()


def test_package_photos_keep_the_held_out_ones_out() -> None:
    train = package_photos()
    held = package_photos(held_out=True)
    assert len(train) >= 8
    assert set(held) == set(HELD_OUT_PHOTOS)
    assert not set(train) & set(held)
    assert not set(train) & set(UNTRAINED_PHOTOS)
    for image in (*train.values(), *held.values()):
        assert image.dtype == np.uint8 and image.ndim == 2 and min(image.shape) >= 150


def test_held_out_photos_are_neither_training_photos_nor_render_textures() -> None:
    # A photo that textures the rendered training sequences has been trained on.
    held = set(HELD_OUT_PHOTOS)
    assert held <= set(PHOTOS)
    assert not held & set(textures.PHOTOS)
    assert set(package_photos(held_out=True)) == held  # each loads from an installed package
    train = package_photos()
    assert len(train) == len(PHOTOS) - len(HELD_OUT_PHOTOS) - len(UNTRAINED_PHOTOS)


def test_test_pairs_per_kernel() -> None:
    """``degrade_lr``'s kernel: the paper's by default, the others as :func:`reduce` gives."""
    hr = np.clip(np.rint(_texture()[:66, :66] * 255), 0, 255).astype(np.uint8)
    default = degrade_lr(hr, (30, 30), noise=0.0)
    np.testing.assert_array_equal(default, degrade_lr(hr, (30, 30), noise=0.0, kernel="bicubic_aa"))
    for kernel in ("area", "decimate"):
        lr = degrade_lr(hr, (30, 30), noise=0.0, kernel=kernel)
        expect = reduce(hr.astype(np.float32) / 255, 30, 30, kernel)
        np.testing.assert_array_equal(lr, np.clip(np.rint(expect * 255), 0, 255).astype(np.uint8))
        assert not np.array_equal(lr, default)
    with pytest.raises(ValueError, match="unknown kernel"):
        degrade_lr(hr, (30, 30), kernel="nearest")
    noisy = degrade_lr(hr, (30, 30), kernel="area", index=3)
    again = degrade_lr(hr, (30, 30), kernel="area", index=3)
    np.testing.assert_array_equal(noisy, again)  # the noise is seeded by (seed, index)
    assert int((noisy != degrade_lr(hr, (30, 30), noise=0.0, kernel="area")).sum()) > 0


def test_photo_pairs_are_the_held_out_photos_at_exact_scales() -> None:
    for scale in (Fraction(11, 5), Fraction(11, 3)):
        pairs = list(iter_photo_pairs(scale, kernel="area"))
        assert sorted(p.sequence for p in pairs) == sorted(HELD_OUT_PHOTOS)
        for pair in pairs:
            h, w = pair.hr.shape
            assert h % 11 == 0 and w % 11 == 0
            assert pair.lr.shape == (h * scale.denominator // 11, w * scale.denominator // 11)
            assert pair.lr.dtype == np.uint8
