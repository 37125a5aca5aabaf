"""Type stubs of the compiled core ``srvo._srvo`` (checked by ``mypy.stubtest`` in CI)."""

from collections.abc import Sequence
from typing import final

import numpy as np
from numpy.typing import NDArray

__version__: str
__all__ = [
    "Camera",
    "ConvergenceError",
    "Odometry",
    "OdometryResult",
    "Rectifier",
    "Renderer",
    "Scene",
    "SrvoError",
    "Tracker",
    "TrackingResult",
    "__version__",
    "build_pyramid",
    "motion_hypotheses",
    "select_pixels",
]

class SrvoError(Exception):
    """Base class of srvo's engine errors."""

class ConvergenceError(SrvoError):
    """An iterative computation did not converge."""

@final
class Camera:
    """A camera: pinhole intrinsics in pixels (pixel-centre convention) plus a lens distortion.

    ``distortion`` is ``"none"``, ``"fov"`` (``omega``), ``"radtan"`` (``k1 k2 p1 p2``),
    ``"plumb_bob"`` (``k1 k2 p1 p2 k3``, OpenCV's order), ``"rational"`` (``k1 k2 p1 p2 k3 k4 k5
    k6``) or ``"equidistant"`` (``k1 k2 k3 k4``, OpenCV's fisheye model).
    """

    def __new__(
        cls,
        width: int,
        height: int,
        fx: float,
        fy: float,
        cx: float,
        cy: float,
        *,
        distortion: str = "none",
        params: Sequence[float] = ...,
    ) -> Camera: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def fx(self) -> float: ...
    @property
    def fy(self) -> float: ...
    @property
    def cx(self) -> float: ...
    @property
    def cy(self) -> float: ...
    @property
    def distortion(self) -> str: ...
    @property
    def params(self) -> list[float]: ...
    def relative(self) -> tuple[float, float, float, float]: ...
    def scaled(self, scale_x: float, scale_y: float, width: int, height: int) -> Camera: ...
    def cropped(self, left: int, top: int, width: int, height: int) -> Camera: ...
    def project(self, points_in_camera: NDArray[np.float64]) -> NDArray[np.float64]: ...
    def pixel_from_normalized(self, xy: NDArray[np.float64]) -> NDArray[np.float64]: ...
    def normalized_from_pixel(self, uv: NDArray[np.float64]) -> NDArray[np.float64]: ...
    def k_matrix(self) -> NDArray[np.float64]: ...
    def __eq__(self, other: object, /) -> bool: ...
    def __ne__(self, other: object, /) -> bool: ...

@final
class Rectifier:
    """Rectifies raw frames of a (distorted) camera to a pinhole output."""

    def __new__(
        cls, camera: Camera, output: str | Camera, width: int, height: int
    ) -> Rectifier: ...
    @property
    def output(self) -> Camera: ...
    @property
    def input(self) -> Camera: ...
    def remap(self) -> NDArray[np.float32]: ...
    def rectify(self, image: NDArray[np.float32] | NDArray[np.uint8]) -> NDArray[np.float32]: ...

@final
class Scene:
    """A textured box scene (see ``srvo.data.scene`` for the row layout of ``boxes``)."""

    def __new__(
        cls,
        textures: Sequence[NDArray[np.float32]],
        boxes: NDArray[np.float64],
        *,
        light_towards: tuple[float, float, float] = ...,
        ambient: float = 0.45,
    ) -> Scene: ...
    @property
    def num_boxes(self) -> int: ...
    @property
    def num_textures(self) -> int: ...

@final
class Renderer:
    """Renders scenes through one camera (rays are precomputed at construction)."""

    def __new__(cls, camera: Camera) -> Renderer: ...
    @property
    def camera(self) -> Camera: ...
    def render(
        self, scene: Scene, world_from_camera: NDArray[np.float64]
    ) -> tuple[NDArray[np.float32], NDArray[np.float32]]: ...

def build_pyramid(
    image: NDArray[np.uint8] | NDArray[np.float32], camera: Camera
) -> list[NDArray[np.float32]]:
    """The image pyramid (DSO's level rule): one ``(H_l, W_l, 4)`` float32 array per level,
    finest first, holding ``(I, dI/dx, dI/dy, |grad I|^2)`` in 0-255 units. The arrays own the
    Rust buffers (moved, not copied)."""

def select_pixels(
    image: NDArray[np.uint8] | NDArray[np.float32],
    camera: Camera,
    *,
    target_points: int = 2000,
    threshold_offset: float = 7.0,
    seed: int = 3141592,
) -> tuple[NDArray[np.float64], NDArray[np.uint8]]:
    """DSO's gradient-threshold pixel selection: ``(N, 2)`` pixel coordinates ``(x, y)`` in
    raster order and ``(N,)`` block factors 1/2/4. Raises ``SrvoError`` on a blank image."""

def motion_hypotheses(
    last_from_reference: NDArray[np.float64], last_from_previous: NDArray[np.float64]
) -> list[NDArray[np.float64]]:
    """DSO's 31 motion hypotheses as 4x4 ``target_from_reference`` arrays, in trial order."""

@final
class TrackingResult:
    """The result of one tracking call."""

    @property
    def target_from_reference(self) -> NDArray[np.float64]: ...
    @property
    def affine(self) -> tuple[float, float]: ...
    @property
    def log_affine(self) -> float: ...
    @property
    def rmse_per_level(self) -> list[float]: ...
    @property
    def iterations_per_level(self) -> list[int]: ...
    @property
    def flow_translation_px(self) -> float: ...
    @property
    def flow_rotation_translation_px(self) -> float: ...
    @property
    def valid_fraction(self) -> float: ...
    @property
    def saturated_fraction(self) -> float: ...
    @property
    def hypotheses_tried(self) -> int: ...
    @property
    def quality(self) -> str: ...
    @property
    def is_good(self) -> bool: ...
    def keyframe_score(self) -> float: ...

@final
class Tracker:
    """DSO's coarse tracker: SE(3) + affine direct alignment, coarse to fine."""

    def __new__(
        cls,
        camera: Camera,
        *,
        optimize_affine: bool = True,
        huber: float = 9.0,
        cutoff: float = 20.0,
        max_iterations: Sequence[int] | None = None,
    ) -> Tracker: ...
    def track(
        self,
        reference_image: NDArray[np.uint8] | NDArray[np.float32],
        points: NDArray[np.float64],
        inverse_depths: NDArray[np.float64],
        target_image: NDArray[np.uint8] | NDArray[np.float32],
        *,
        initial: NDArray[np.float64] | None = None,
        hypotheses: Sequence[NDArray[np.float64]] | None = None,
        affine: tuple[float, float] = ...,
        exposure_ratio: float = 1.0,
        last_rmse: float | None = None,
    ) -> TrackingResult: ...

@final
class OdometryResult:
    """The result of one frame of :class:`Odometry`."""

    @property
    def pose(self) -> NDArray[np.float64]: ...
    @property
    def status(self) -> str: ...
    @property
    def active_points(self) -> int: ...
    @property
    def is_keyframe(self) -> bool: ...
    @property
    def milliseconds(self) -> float: ...
    @property
    def index(self) -> int: ...
    @property
    def timestamp(self) -> float: ...
    @property
    def tracking_rmse(self) -> float: ...
    @property
    def segment(self) -> int: ...
    @property
    def loss_reason(self) -> str | None: ...

@final
class Odometry:
    """Monocular direct sparse odometry (DSO-class): feed rectified frames in order."""

    def __new__(
        cls, camera: Camera, config: str | dict[str, float | int | bool | str] | None = None
    ) -> Odometry: ...
    def track(
        self,
        image: NDArray[np.uint8] | NDArray[np.float32],
        timestamp: float,
        exposure: float | None = None,
    ) -> OdometryResult: ...
    def trajectory(
        self,
    ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]: ...
    def trajectory_segments(self) -> NDArray[np.int64]: ...
    def segments(self) -> list[int]: ...
    def statuses(self) -> list[str]: ...
    def keyframes(
        self,
    ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]: ...
    def points(self) -> NDArray[np.float32]: ...
    def reset(self) -> None: ...
    @property
    def working_camera(self) -> Camera: ...
    @property
    def is_initialized(self) -> bool: ...
    @property
    def segment(self) -> int: ...
    @property
    def num_frames(self) -> int: ...
