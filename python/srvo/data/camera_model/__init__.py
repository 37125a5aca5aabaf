"""A low-cost camera model: what cheap cameras do to a frame, applied in physical order.

1. motion blur from the true image motion, with an optional rolling shutter (:mod:`.motion`);
2. vignetting, 3. exposure drift and gain jitter, 4. resize to the sensor (pixel integration),
5. shot and read noise, the response curve and 8-bit quantisation, 6. JPEG, 7. salt and pepper
(:mod:`.sensor`). :mod:`.presets` names the settings; :mod:`.pipeline` runs them on a frame.
"""

from __future__ import annotations

from srvo.data.camera_model.pipeline import CameraModel, FrameContext
from srvo.data.camera_model.presets import PRESETS, CameraModelConfig, preset

__all__ = ["PRESETS", "CameraModel", "CameraModelConfig", "FrameContext", "preset"]
