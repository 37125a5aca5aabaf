"""Sequences: the TUM monoVO layout (read lazily, written frame by frame), readers for TUM RGB-D,
EuRoC MAV and KITTI odometry folders (:func:`open_sequence`), the synthetic renderer with exact
ground truth, and the reference paper's degradations."""

from __future__ import annotations

from srvo.data.camera_file import CameraCalibration, read_camera_file, write_camera_file
from srvo.data.degrade import DegradeConfig, degrade_sequence, plan_resize, salt_and_pepper
from srvo.data.layouts import LAYOUTS, detect_layout, open_sequence
from srvo.data.photometric import PhotometricCalibration
from srvo.data.resize import bicubic_resize
from srvo.data.sequence import Sequence, SequenceWriter
from srvo.data.synth import SynthConfig, synthesize
from srvo.data.times import FrameTimes

__all__ = [
    "LAYOUTS",
    "CameraCalibration",
    "DegradeConfig",
    "FrameTimes",
    "PhotometricCalibration",
    "Sequence",
    "SequenceWriter",
    "SynthConfig",
    "bicubic_resize",
    "degrade_sequence",
    "detect_layout",
    "open_sequence",
    "plan_resize",
    "read_camera_file",
    "salt_and_pepper",
    "synthesize",
    "write_camera_file",
]
