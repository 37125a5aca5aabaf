"""Super-resolution and denoising of low-resolution, salt-and-pepper-noisy frames.

Run time (no torch needed): :class:`SuperResolver` (onnxruntime), the classical baselines of
:mod:`srvo.sr.baselines` and the metrics of :mod:`srvo.sr.metrics`. Training and export
(:mod:`srvo.sr.models`, :mod:`srvo.sr.dataset`, :mod:`srvo.sr.train`, :mod:`srvo.sr.export`)
need the ``train`` extra and are imported only on demand.

>>> import numpy as np
>>> from srvo.sr import SuperResolver
>>> sr = SuperResolver("median_bicubic", size=(704, 528))
>>> sr(np.full((240, 320), 128, np.uint8)).shape
(528, 704)
"""

from __future__ import annotations

from srvo.sr.baselines import CLASSICAL_METHODS, bicubic_upsample, classical_sr, switching_median
from srvo.sr.infer import METHODS, ModelLoadError, OnnxModel, SuperResolver
from srvo.sr.metrics import psnr, ssim

__all__ = [
    "CLASSICAL_METHODS",
    "METHODS",
    "ModelLoadError",
    "OnnxModel",
    "SuperResolver",
    "bicubic_upsample",
    "classical_sr",
    "psnr",
    "ssim",
    "switching_median",
]
