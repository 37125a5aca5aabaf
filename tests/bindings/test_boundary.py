"""The Python boundary: errors are typed exceptions, never panics; the GIL is released."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import srvo
from srvo._srvo import Camera, ConvergenceError, Rectifier, Renderer, Scene, SrvoError
from srvo.data.scene import build_scene
from srvo.errors import SequenceFormatError


def test_exception_hierarchy() -> None:
    assert issubclass(ConvergenceError, SrvoError)
    assert issubclass(SequenceFormatError, SrvoError) and issubclass(
        SequenceFormatError, ValueError
    )
    assert srvo.__version__


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"fx": -1.0}, "focal lengths must be positive"),
        ({"fx": float("nan")}, "must be finite"),
        ({"width": 0}, "empty image size"),
        ({"distortion": "fov", "params": [5.0]}, "omega must be in"),
        ({"distortion": "radtan", "params": [0.1]}, "takes 4 parameters"),
        ({"distortion": "kb9"}, "unknown distortion"),
    ],
)
def test_bad_cameras_raise_value_error(kwargs: dict[str, object], fragment: str) -> None:
    args: dict[str, object] = {
        "width": 64,
        "height": 48,
        "fx": 50.0,
        "fy": 50.0,
        "cx": 31.5,
        "cy": 23.5,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=fragment):
        Camera(**args)  # type: ignore[arg-type]


def test_points_must_be_n_by_3_float64() -> None:
    cam = Camera(64, 48, 50.0, 50.0, 31.5, 23.5)
    with pytest.raises(ValueError, match=r"expected \(N, 3\) float64 array, got shape \[4, 2\]"):
        cam.project(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="float32"):
        cam.project(np.zeros((4, 3), np.float32))
    behind = cam.project(np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]]))
    assert np.isnan(behind[0]).all() and behind[1].tolist() == [31.5, 23.5]


def test_a_crop_that_cannot_exist_is_a_convergence_error() -> None:
    # omega near pi: almost the whole image lies beyond 90 degrees, no pinhole crop covers it.
    cam = Camera(64, 48, 5.0, 5.0, 31.5, 23.5, distortion="fov", params=[3.1])
    with pytest.raises(ConvergenceError):
        Rectifier(cam, "crop", 32, 24)


def test_scene_and_pose_validation() -> None:
    tex = [np.ones((4, 4), np.float32)]
    row = build_scene("room", 0).boxes[0].row()
    row[16::5] = 0.0  # every face uses texture 0
    with pytest.raises(ValueError, match=r"expected \(N, 46\) float64 array"):
        Scene(tex, np.zeros((1, 10)))
    bad = row.copy()
    bad[16] = 3.0  # texture index out of range
    with pytest.raises(ValueError, match="face texture 3 but the scene has 1 textures"):
        Scene(tex, bad[None])
    bad = row.copy()
    bad[0] = 2.0  # not a rotation
    with pytest.raises(ValueError, match="not a rotation"):
        Scene(tex, bad[None])
    with pytest.raises(ValueError, match=r"textures\[0\]: non-finite texel|textures\[0\]"):
        Scene([np.full((2, 2), np.nan, np.float32)], row[None])
    scene = Scene(tex, row[None])
    renderer = Renderer(Camera(32, 24, 20.0, 20.0, 15.5, 11.5))
    with pytest.raises(ValueError, match=r"\(4, 4\) float64"):
        renderer.render(scene, np.eye(3))
    pose = np.eye(4)
    pose[0, 0] = np.nan
    with pytest.raises(ValueError, match="not a rotation"):
        renderer.render(scene, pose)


def test_rendering_releases_the_gil_and_is_thread_safe() -> None:
    spec = build_scene("room", 1)
    scene, renderer = spec.compile(), Renderer(Camera(160, 120, 96.0, 96.0, 79.5, 59.5))
    poses = []
    for k in range(8):
        pose = np.eye(4)
        pose[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]
        pose[:3, 3] = [0.05 * k, 0.0, 1.3]
        poses.append(pose)
    serial = [renderer.render(scene, p)[0] for p in poses]
    with ThreadPoolExecutor(max_workers=4) as pool:
        parallel = list(pool.map(lambda p: renderer.render(scene, p)[0], poses))
    for a, b in zip(serial, parallel, strict=True):
        assert np.array_equal(a, b)


def _main_thread_rate_during(call: Callable[[], object]) -> float:
    """Iterations per second a tight Python loop in this thread makes while ``call`` runs in
    another thread (three times), counted only inside the calls."""
    spans: list[tuple[float, float]] = []

    def work() -> None:
        for _ in range(3):
            start = time.perf_counter()
            call()
            spans.append((start, time.perf_counter()))

    worker = threading.Thread(target=work)
    stamps: list[float] = []
    worker.start()
    while worker.is_alive():
        stamps.append(time.perf_counter())
    worker.join()
    inside = sum(1 for t in stamps if any(a < t < b for a, b in spans))
    return inside / sum(b - a for a, b in spans)


def test_the_gil_is_released_while_rendering() -> None:
    """Python keeps running at full speed in another thread while a render is inside Rust.

    The reference is a C call that holds the GIL (``str.count`` on a long string): during it the
    loop here only runs in the interpreter's occasional hand-overs.
    """
    spec = build_scene("open", 2)
    scene, renderer = spec.compile(), Renderer(Camera(1280, 1024, 768.0, 768.0, 639.5, 511.5))
    pose = np.eye(4)
    pose[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]
    pose[:3, 3] = [0.0, 0.0, 1.6]
    text = "ab" * 30_000_000
    held = _main_thread_rate_during(lambda: text.count("abb"))
    released = _main_thread_rate_during(lambda: renderer.render(scene, pose))
    assert released > 4 * held, (released, held)
