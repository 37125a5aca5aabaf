"""Classical baselines: the switching median, the shared bicubic, and the no-torch rule."""

from __future__ import annotations

import subprocess
import sys

import cv2
import numpy as np
import pytest

from srvo.data.degrade import salt_and_pepper
from srvo.sr.baselines import (
    CLASSICAL_METHODS,
    bicubic_upsample,
    classical_sr,
    impulse_mask,
    switching_median,
    to_uint8,
)
from srvo.sr.metrics import psnr
from srvo.sr.pairs import downscale


def test_switching_median_touches_only_impulses(hr_frame: np.ndarray) -> None:
    clean = downscale(hr_frame, (320, 240))
    noisy, mask = salt_and_pepper(clean, 0.004, np.random.default_rng(1))
    out = switching_median(noisy)
    untouched = ~impulse_mask(noisy)
    np.testing.assert_array_equal(out[untouched], noisy[untouched])
    median = cv2.medianBlur(noisy, 3)
    np.testing.assert_array_equal(out[mask], median[mask])
    assert psnr(out, clean) > psnr(noisy, clean) + 10


def test_bicubic_is_torch_bicubic(rng: np.random.Generator) -> None:
    torch = pytest.importorskip("torch")
    lr = rng.integers(0, 256, (24, 32)).astype(np.uint8)
    ours = bicubic_upsample(lr, 70, 52)
    x = torch.from_numpy(lr.astype(np.float32) / 255)[None, None]
    ref = torch.nn.functional.interpolate(x, size=(52, 70), mode="bicubic", align_corners=False)
    np.testing.assert_allclose(ours, ref[0, 0].numpy(), atol=1e-5)


@pytest.mark.parametrize("method", CLASSICAL_METHODS)
def test_classical_methods(hr_frame: np.ndarray, method: str) -> None:
    lr = downscale(hr_frame, (192, 144))
    noisy, _ = salt_and_pepper(lr, 0.004, np.random.default_rng(0))
    out = to_uint8(classical_sr(noisy, 704, 528, method))
    assert out.shape == (528, 704)
    assert psnr(out, hr_frame) > 15


def test_classical_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="unknown classical method"):
        classical_sr(np.zeros((8, 8), np.uint8), 16, 16, "nearest")
    with pytest.raises(ValueError, match="uint8"):
        switching_median(np.zeros((8, 8), np.float32))
    with pytest.raises(ValueError, match="2-D"):
        bicubic_upsample(np.zeros((8, 8, 3), np.uint8), 16, 16)


def test_runtime_modules_do_not_need_torch() -> None:
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "import srvo.sr, srvo.sr.infer, srvo.sr.baselines, srvo.sr.metrics, srvo.sr.table1\n"
        "import srvo.sr.sequence, srvo.sr.cli, srvo.cli\n"
        "import numpy as np\n"
        "sr = srvo.sr.SuperResolver('median_lanczos', size=(44, 33))\n"
        "out = sr(np.zeros((15, 20), np.uint8))\n"
        "assert out.shape == (33, 44) and out.dtype == np.uint8\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
