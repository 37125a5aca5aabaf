"""Super-resolution at run time: onnxruntime + numpy + OpenCV, no torch.

:class:`SuperResolver` turns uint8 (or float on the same 0–255 scale, see :mod:`srvo.frames`)
low-resolution frames into uint8
frames at the target size, by a classical method (:data:`srvo.sr.baselines.CLASSICAL_METHODS`)
or an ONNX model (an exported file, or the shipped weights by name: ``paper``, ``fast``). The
onnxruntime session uses full graph optimisation, a configurable intra-op thread count and no
spin-waiting (so it shares the CPU with odometry); the CUDA provider is used when present.

Models of input kind ``"hr"`` get the frame upsampled by :func:`srvo.sr.baselines.
bicubic_upsample` (the bicubic of training); ``"lr"`` models get the frame itself and must scale
its size to the target exactly. ``fast`` names one ``"lr"`` model per scale and picks by input
size; ``paper`` is one model for every scale, or a per-scale fine-tuned copy where one is
shipped (``paper_x11-3.onnx``).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from srvo.errors import ModelOutputError, SrvoError
from srvo.frames import unit_float_from_frame
from srvo.limits import check_image_size
from srvo.sr.baselines import CLASSICAL_METHODS, bicubic_upsample, classical_sr, to_uint8

__all__ = [
    "LEARNED_METHODS",
    "METHODS",
    "WEIGHTS_DIR",
    "ModelInfo",
    "ModelLoadError",
    "OnnxModel",
    "SuperResolver",
    "shipped_model",
]

logger = logging.getLogger(__name__)

WEIGHTS_DIR = Path(__file__).with_name("weights")
"""Where the shipped ONNX models live."""
_SHIPPED: dict[str, dict[Fraction | None, str]] = {
    "paper": {None: "paper.onnx", Fraction(11, 3): "paper_x11-3.onnx"},
    "fast": {Fraction(11, 5): "fast_x11-5.onnx", Fraction(11, 3): "fast_x11-3.onnx"},
}
LEARNED_METHODS: tuple[str, ...] = tuple(_SHIPPED)
"""Shipped learned methods (``--method`` names that need no ``--model``)."""
METHODS: tuple[str, ...] = (*CLASSICAL_METHODS, *LEARNED_METHODS, "onnx")
"""Every ``--method``; ``onnx`` needs an explicit model file."""


class ModelLoadError(SrvoError, ValueError):
    """A model file exists but is not a usable srvo SR model (corrupt, wrong graph)."""


@dataclass(frozen=True)
class ModelInfo:
    """What an exported model's ``srvo.*`` metadata says.

    Attributes:
        arch: Architecture name.
        input_kind: ``"hr"`` or ``"lr"``.
        scale: The fixed scale of ``"lr"`` models, else ``None``.
        kwargs: Constructor arguments.
        extra: All metadata entries.
    """

    arch: str
    input_kind: str
    scale: Fraction | None
    kwargs: dict[str, Any]
    extra: dict[str, str]


def shipped_model(method: str, lr_size: tuple[int, int] | None, size: tuple[int, int]) -> Path:
    """The shipped ONNX file for ``method`` at ``lr_size → size``.

    Raises:
        ValueError: Not a shipped method, or no shipped model for that scale.
        FileNotFoundError: The file is missing from the installation.
    """
    if method not in _SHIPPED:
        raise ValueError(f"no shipped weights for {method!r}; shipped: {LEARNED_METHODS}")
    table = _SHIPPED[method]
    scale = None
    if lr_size is not None:
        scale = Fraction(size[0], lr_size[0])
        if Fraction(size[1], lr_size[1]) != scale:
            raise ValueError(f"{lr_size} -> {size} scales the axes differently")
    specific = table.get(scale) if scale is not None else None
    if specific is not None and (WEIGHTS_DIR / specific).is_file():
        name = specific  # a model fine-tuned for this scale
    elif None in table:
        name = table[None]
    else:
        if lr_size is None:
            raise ValueError(f"{method!r} needs the input size to pick a model")
        known = ", ".join(str(s) for s in table if s is not None)
        raise ValueError(
            f"no shipped {method!r} model for {lr_size[0]}x{lr_size[1]} -> "
            f"{size[0]}x{size[1]} (scales available: {known})"
        )
    path = WEIGHTS_DIR / name
    if not path.is_file():
        raise FileNotFoundError(f"shipped model missing: {path}")
    return path


def _session_options(threads: int, spinning: bool) -> Any:
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    flag = "1" if spinning else "0"
    so.add_session_config_entry("session.intra_op.allow_spinning", flag)
    so.add_session_config_entry("session.inter_op.allow_spinning", flag)
    so.log_severity_level = 3
    return so


class OnnxModel:
    """One exported SR model in an onnxruntime session.

    Args:
        path: The ``.onnx`` file.
        threads: Intra-op threads (the physical cores you can spare).
        spinning: Let idle worker threads spin-wait (faster alone, wasteful when sharing).
        providers: Execution providers (default: CUDA when available, then CPU).

    Raises:
        FileNotFoundError: No such file.
        ModelLoadError: The file is not a readable ONNX model with one ``(1, 1, h, w)`` input.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        threads: int = 1,
        spinning: bool = False,
        providers: list[str] | None = None,
    ) -> None:
        import onnxruntime as ort

        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"no such model file: {self.path}")
        if providers is None:
            available = ort.get_available_providers()
            providers = [p for p in ("CUDAExecutionProvider",) if p in available]
            providers.append("CPUExecutionProvider")
        try:
            self.session = ort.InferenceSession(
                str(self.path), _session_options(threads, spinning), providers=providers
            )
        except Exception as error:  # onnxruntime raises its own unrelated types
            raise ModelLoadError(f"{self.path}: not a loadable ONNX model ({error})") from error
        inputs = self.session.get_inputs()
        if len(inputs) != 1 or len(inputs[0].shape) != 4:
            raise ModelLoadError(f"{self.path}: expected one (1, 1, h, w) input")
        self.input_name = inputs[0].name
        meta = dict(self.session.get_modelmeta().custom_metadata_map)
        kind = meta.get("srvo.input_kind", "hr")
        if kind not in ("hr", "lr"):
            raise ModelLoadError(f"{self.path}: unknown srvo.input_kind {kind!r}")
        scale_text = meta.get("srvo.scale", "")
        scale = Fraction(scale_text) if scale_text else None
        if kind == "lr" and scale is None:
            raise ModelLoadError(f"{self.path}: an 'lr' model without srvo.scale metadata")
        self.info = ModelInfo(
            meta.get("srvo.arch", "unknown"),
            kind,
            scale,
            json.loads(meta.get("srvo.kwargs", "{}")),
            meta,
        )

    def __call__(self, lr: NDArray[np.float32], size: tuple[int, int]) -> NDArray[np.float32]:
        """Runs the model on a float32 ``[0, 1]`` LR frame; float32 ``size`` out (unclipped).

        Raises:
            ValueError: The model cannot produce ``size`` from this input.
        """
        width, height = size
        h, w = lr.shape
        if self.info.input_kind == "hr":
            x = bicubic_upsample(lr, width, height)
        else:
            scale = self.info.scale
            assert scale is not None
            num, den = scale.numerator, scale.denominator
            if h % den or w % den or (w * num // den, h * num // den) != (width, height):
                raise ValueError(
                    f"{self.path.name} scales by {scale} (sides must be multiples of {den}): "
                    f"a {w}x{h} input cannot give {width}x{height}"
                )
            x = lr
        out = self.session.run(None, {self.input_name: np.ascontiguousarray(x[None, None])})[0]
        result: NDArray[np.float32] = np.asarray(out, np.float32)[0, 0]
        if not np.isfinite(result).all():
            raise ModelOutputError(
                f"{self.path}: the model produced {int((~np.isfinite(result)).sum())} NaN or "
                "infinite values (a broken or mismatched model file)"
            )
        if result.shape != (height, width):
            raise ValueError(
                f"{self.path.name} returned {result.shape[::-1]}, not {width}x{height}"
            )
        return result


def _as_unit_float(frame: NDArray[Any]) -> NDArray[np.float32]:
    return unit_float_from_frame(frame)  # the API's one convention: see srvo.frames


class SuperResolver:
    """Low-resolution frames in, uint8 frames at ``size`` out.

    Args:
        method: One of :data:`METHODS`.
        size: Output ``(width, height)``.
        model: An exported ``.onnx`` file (required for ``"onnx"``; overrides the shipped
            weights of ``paper``/``fast``).
        threads: onnxruntime intra-op threads.
        spinning: Allow spin-waiting threads.

    Raises:
        ValueError: Unknown method or bad size.
        FileNotFoundError / ModelLoadError: See :class:`OnnxModel`.
    """

    def __init__(
        self,
        method: str = "paper",
        *,
        size: tuple[int, int] = (704, 528),
        model: str | Path | None = None,
        threads: int = 1,
        spinning: bool = False,
    ) -> None:
        if method not in METHODS:
            raise ValueError(f"unknown SR method {method!r}; expected one of {METHODS}")
        if min(size) < 1:
            raise ValueError(f"output size must be positive, got {size}")
        check_image_size(size[0], size[1], "SR output size")
        if method in CLASSICAL_METHODS and model is not None:
            raise ValueError(f"{method!r} is classical and takes no model file")
        if method == "onnx" and model is None:
            raise ValueError("method 'onnx' needs a model file")
        self.method = method
        self.size = size
        self.threads = threads
        self.spinning = spinning
        self._model_path = Path(model) if model is not None else None
        self._models: dict[Path, OnnxModel] = {}
        if self._model_path is not None:
            self._load(self._model_path)  # fail early on a bad file
        elif method == "paper":
            self._load(shipped_model("paper", None, size))  # fail early if not installed

    def _load(self, path: Path) -> OnnxModel:
        if path not in self._models:
            self._models[path] = OnnxModel(path, threads=self.threads, spinning=self.spinning)
        return self._models[path]

    def model_for(self, lr_size: tuple[int, int]) -> OnnxModel | None:
        """The ONNX model used for ``lr_size`` inputs (``None`` for classical methods)."""
        if self.method in CLASSICAL_METHODS:
            return None
        path = self._model_path or shipped_model(self.method, lr_size, self.size)
        return self._load(path)

    def __call__(self, frame: NDArray[Any]) -> NDArray[np.uint8]:
        """Super-resolves one ``(h, w)`` uint8 frame or float frame on the 0–255 scale.

        Raises:
            TypeError: Not a numpy array.
            InvalidFrameError: Wrong rank or dtype, NaN/inf or values outside ``[0, 255]``.
            ValueError: A size the model cannot scale to ``size``.
            ModelOutputError: The model produced NaN or infinite values.
        """
        lr = _as_unit_float(frame)
        width, height = self.size
        if self.method in CLASSICAL_METHODS:
            if frame.dtype == np.uint8:
                return to_uint8(classical_sr(frame, width, height, self.method))
            return to_uint8(classical_sr(to_uint8(lr), width, height, self.method))
        model = self.model_for((lr.shape[1], lr.shape[0]))
        assert model is not None
        return to_uint8(model(lr, self.size))
