"""Type stubs of the compiled core ``srvo._srvo`` (checked by ``mypy.stubtest`` in CI)."""

from collections.abc import Sequence
from typing import final

import numpy as np
from numpy.typing import NDArray

__version__: str
__all__ = [
    "Camera",
    "ConvergenceError",
    "Rectifier",
    "Renderer",
    "Scene",
    "SrvoError",
    "__version__",
]

class SrvoError(Exception):
    """Base class of srvo's engine errors."""

class ConvergenceError(SrvoError):
    """An iterative computation did not converge."""

@final
class Camera:
    """A camera: pinhole intrinsics in pixels (pixel-centre convention) plus a lens distortion."""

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
