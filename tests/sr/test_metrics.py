"""PSNR and SSIM against scikit-image with the Wang 2004 settings."""

from __future__ import annotations

import math

import numpy as np
import pytest
from skimage import data
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

from srvo.sr.metrics import default_shave, psnr, ssim


def _pair(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    ref = data.camera()
    noisy = np.clip(ref + rng.normal(0, 12, ref.shape), 0, 255).astype(np.uint8)
    return noisy, ref


def _sk_ssim(a: np.ndarray, b: np.ndarray) -> float:
    return float(
        structural_similarity(
            b, a, gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=255
        )
    )


@pytest.mark.parametrize("shave", [0, 3, 4])
def test_matches_skimage(rng: np.random.Generator, shave: int) -> None:
    a, b = _pair(rng)
    cut = (slice(shave, -shave or None),) * 2
    assert ssim(a, b, shave=shave) == pytest.approx(_sk_ssim(a[cut], b[cut]), abs=1e-6)
    expected = peak_signal_noise_ratio(b[cut], a[cut], data_range=255)
    assert psnr(a, b, shave=shave) == pytest.approx(expected, abs=1e-6)


def test_matches_skimage_on_blurred_704x528(rng: np.random.Generator) -> None:
    ref = rng.integers(0, 256, (528, 704)).astype(np.uint8)
    blurred = ((ref[:, :-1].astype(np.int32) + ref[:, 1:]) // 2).astype(np.uint8)
    ref = ref[:, :-1]
    assert ssim(blurred, ref) == pytest.approx(_sk_ssim(blurred, ref), abs=1e-6)


def test_identical_and_known_values() -> None:
    img = np.full((32, 32), 100, np.uint8)
    assert psnr(img, img) == math.inf
    assert ssim(img, img) == pytest.approx(1.0)
    other = img + np.uint8(1)
    assert psnr(other, img) == pytest.approx(10 * math.log10(255**2))


def test_default_shave() -> None:
    assert default_shave(11 / 5) == 3
    assert default_shave(11 / 3) == 4


@pytest.mark.parametrize(
    ("a", "b", "message"),
    [
        (np.zeros((16, 16), np.float32), np.zeros((16, 16), np.uint8), "uint8"),
        (np.zeros((16, 16, 3), np.uint8), np.zeros((16, 16, 3), np.uint8), "2-D"),
        (np.zeros((16, 16), np.uint8), np.zeros((16, 17), np.uint8), "shapes differ"),
    ],
)
def test_rejects_bad_input(a: np.ndarray, b: np.ndarray, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        psnr(a, b)
    with pytest.raises(ValueError, match=message):
        ssim(a, b)


def test_ssim_needs_the_window() -> None:
    with pytest.raises(ValueError, match="11"):
        ssim(np.zeros((8, 8), np.uint8), np.zeros((8, 8), np.uint8))
