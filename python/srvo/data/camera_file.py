"""The TUM monoVO / DSO ``camera.txt`` format.

Four lines:

1. the model and its parameters: ``FOV fx fy cx cy omega`` (or 5 numbers with no prefix: FOV when
   ``omega != 0``, pinhole when it is 0), ``Pinhole fx fy cx cy 0``, ``RadTan fx fy cx cy k1 k2 p1
   p2`` (8 numbers, prefix optional), ``EquiDistant`` / ``KannalaBrandt fx fy cx cy k1 k2 k3 k4``,
   and two OpenCV models DSO does not read: ``PlumbBob fx fy cx cy k1 k2 p1 p2 k3`` and
   ``Rational fx fy cx cy k1 k2 p1 p2 k3 k4 k5 k6`` (OpenCV's coefficient order);
2. ``width height`` of the raw images;
3. the rectified output: ``crop``, ``full``, ``none`` or explicit ``fx fy cx cy 0``;
4. ``width height`` of the rectified output.

Intrinsics are *relative* to the image size when ``cx < 1`` and ``cy < 1`` (then
``fx·w, fy·h, cx·w − 0.5, cy·h − 0.5`` in pixels, DSO's pixel-centre convention), absolute pixels
otherwise. The writer emits absolute values with full precision, so write → read is exact.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from srvo._srvo import Camera, Rectifier
from srvo.errors import SequenceFormatError, read_text_lines
from srvo.limits import check_image_size

__all__ = ["CameraCalibration", "read_camera_file", "write_camera_file"]

_MODEL_PARAMS = {
    "fov": 5,
    "pinhole": 5,
    "radtan": 8,
    "equidistant": 8,
    "kannalabrandt": 8,
    "plumbbob": 9,
    "rational": 12,
}
# camera.txt model name -> srvo._srvo.Camera distortion name, for the OpenCV models.
_OPENCV_MODELS = {"plumbbob": "plumb_bob", "rational": "rational"}
_OUTPUT_KEYWORDS = ("crop", "full", "none")


@dataclass(frozen=True)
class CameraCalibration:
    """A raw camera and how its frames are rectified.

    Attributes:
        camera: The raw (possibly distorted) camera.
        output: ``"crop"``, ``"full"``, ``"none"`` or an explicit undistorted output camera.
        output_width: Width of rectified frames.
        output_height: Height of rectified frames.
    """

    camera: Camera
    output: str | Camera
    output_width: int
    output_height: int

    def rectifier(self) -> Rectifier:
        """Builds the rectification (remap tables are computed here, once)."""
        return Rectifier(self.camera, self.output, self.output_width, self.output_height)


def _numbers(path: Path, line_no: int, tokens: list[str], expected: str) -> list[float]:
    try:
        values = [float(t) for t in tokens]
    except ValueError:
        raise SequenceFormatError(
            path, f"expected {expected}, got {' '.join(tokens)!r}", line=line_no
        ) from None
    if not all(v == v and abs(v) != float("inf") for v in values):
        raise SequenceFormatError(path, f"non-finite value in {' '.join(tokens)!r}", line=line_no)
    return values


def _size(path: Path, line_no: int, line: str) -> tuple[int, int]:
    tokens = line.split()
    expected = "2 values 'width height'"
    if len(tokens) != 2:
        raise SequenceFormatError(
            path, f"expected {expected}, got {len(tokens)} values", line=line_no
        )
    w, h = _numbers(path, line_no, tokens, expected)
    if w != int(w) or h != int(h) or w <= 0 or h <= 0:
        raise SequenceFormatError(
            path, f"expected positive integer sizes, got {line.strip()!r}", line=line_no
        )
    try:
        check_image_size(int(w), int(h), "size")
    except ValueError as error:
        raise SequenceFormatError(path, str(error), line=line_no) from None
    return int(w), int(h)


def _absolute(
    path: Path, line_no: int, k: list[float], width: int, height: int
) -> tuple[float, float, float, float]:
    fx, fy, cx, cy = k
    if not (fx > 0 and fy > 0):
        raise SequenceFormatError(
            path, f"focal lengths must be positive, got {fx} {fy}", line=line_no
        )
    if cx < 0 or cy < 0:
        raise SequenceFormatError(
            path, f"principal point must not be negative, got cx={cx} cy={cy}", line=line_no
        )
    if cx < 1 and cy < 1:
        return fx * width, fy * height, cx * width - 0.5, cy * height - 0.5
    return fx, fy, cx, cy


def read_camera_file(path: str | Path) -> CameraCalibration:
    """Reads a ``camera.txt``.

    Raises:
        FileNotFoundError: The file does not exist.
        SequenceFormatError: A line has the wrong number or kind of values (the message names the
            line and what it expected).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"camera file not found: {path}")
    lines = [ln for ln in read_text_lines(path)]
    if len(lines) < 4:
        raise SequenceFormatError(
            path, f"expected 4 lines (model, size, output, output size), got {len(lines)}"
        )
    tokens = lines[0].split()
    model = None
    if tokens and tokens[0].lower() in _MODEL_PARAMS:
        model = tokens[0].lower()
        tokens = tokens[1:]
    if model is None:
        if len(tokens) == 5:
            model = "fov"
        elif len(tokens) == 8:
            model = "radtan"
        else:
            raise SequenceFormatError(
                path, f"expected 5 (FOV/pinhole) or 8 (RadTan) values, got {len(tokens)}", line=1
            )
    need = _MODEL_PARAMS[model]
    if len(tokens) != need:
        raise SequenceFormatError(
            path,
            f"model {model} expects {need} values 'fx fy cx cy ...', got {len(tokens)}",
            line=1,
        )
    values = _numbers(path, 1, tokens, f"{need} numbers")
    width, height = _size(path, 2, lines[1])
    fx, fy, cx, cy = _absolute(path, 1, values[:4], width, height)
    extra = values[4:]
    try:
        if model in ("fov", "pinhole"):
            if extra[0] == 0.0:
                camera = Camera(width, height, fx, fy, cx, cy)
            elif model == "pinhole":
                raise SequenceFormatError(
                    path, f"Pinhole expects a trailing 0, got {extra[0]}", line=1
                )
            else:
                camera = Camera(width, height, fx, fy, cx, cy, distortion="fov", params=extra)
        elif model == "radtan":
            camera = Camera(width, height, fx, fy, cx, cy, distortion="radtan", params=extra)
        elif model in _OPENCV_MODELS:
            camera = Camera(
                width, height, fx, fy, cx, cy, distortion=_OPENCV_MODELS[model], params=extra
            )
        else:
            camera = Camera(width, height, fx, fy, cx, cy, distortion="equidistant", params=extra)
    except SequenceFormatError:
        raise
    except ValueError as e:
        raise SequenceFormatError(path, str(e), line=1) from None
    out_width, out_height = _size(path, 4, lines[3])
    out_tokens = lines[2].split()
    output: str | Camera
    if len(out_tokens) == 1 and out_tokens[0].lower() in _OUTPUT_KEYWORDS:
        output = out_tokens[0].lower()
        if output == "none" and (out_width, out_height) != (width, height):
            raise SequenceFormatError(
                path,
                f"output 'none' needs the input size {width} {height}, "
                f"got {out_width} {out_height}",
                line=4,
            )
    elif len(out_tokens) == 5:
        k = _numbers(path, 3, out_tokens, "'crop', 'full', 'none' or 5 values 'fx fy cx cy 0'")
        ofx, ofy, ocx, ocy = _absolute(path, 3, k[:4], out_width, out_height)
        try:
            output = Camera(out_width, out_height, ofx, ofy, ocx, ocy)
        except ValueError as e:
            raise SequenceFormatError(path, str(e), line=3) from None
    else:
        raise SequenceFormatError(
            path,
            "expected 'crop', 'full', 'none' or 5 values 'fx fy cx cy 0', "
            f"got {lines[2].strip()!r}",
            line=3,
        )
    return CameraCalibration(camera, output, out_width, out_height)


def write_camera_file(path: str | Path, calibration: CameraCalibration) -> None:
    """Writes a ``camera.txt`` with absolute intrinsics at full precision."""
    cam = calibration.camera
    k = f"{cam.fx!r} {cam.fy!r} {cam.cx!r} {cam.cy!r}"
    if cam.distortion == "none":
        first = f"Pinhole {k} 0"
    elif cam.distortion == "fov":
        first = f"FOV {k} {cam.params[0]!r}"
    elif cam.distortion == "radtan":
        first = "RadTan " + k + " " + " ".join(repr(p) for p in cam.params)
    elif cam.distortion in ("plumb_bob", "rational"):
        name = "PlumbBob" if cam.distortion == "plumb_bob" else "Rational"
        first = f"{name} {k} " + " ".join(repr(p) for p in cam.params)
    else:
        first = "KannalaBrandt " + k + " " + " ".join(repr(p) for p in cam.params)
    out = calibration.output
    third = out if isinstance(out, str) else f"{out.fx!r} {out.fy!r} {out.cx!r} {out.cy!r} 0"
    text = (
        f"{first}\n{cam.width} {cam.height}\n{third}\n"
        f"{calibration.output_width} {calibration.output_height}\n"
    )
    Path(path).write_text(text)
