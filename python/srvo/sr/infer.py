"""Super-resolution at run time: onnxruntime or OpenVINO + numpy + OpenCV, no torch.

:class:`SuperResolver` turns uint8 (or float on the same 0–255 scale, see :mod:`srvo.frames`)
low-resolution frames into uint8 frames at the target size, by a classical method
(:data:`srvo.sr.baselines.CLASSICAL_METHODS`, any output size) or an ONNX model (an exported
file, or the shipped weights by name: ``paper``, ``fast``, ``rt``). Models run on a backend of
:mod:`srvo.sr.backends` (``backend="auto"`` picks the fastest installed one) with a settable
thread count and no spin-waiting by default (so SR shares the CPU with odometry).

Models of input kind ``"hr"`` get the frame upsampled by :func:`srvo.sr.baselines.
bicubic_upsample` (the bicubic of training) and serve any size; ``"lr"`` models get the frame
itself and serve one rational scale, with input sides multiples of its denominator. ``fast`` and
``rt`` name one ``"lr"`` model per scale and pick by input size; ``paper`` is one model for every
scale, or a per-scale fine-tuned copy where one is shipped (``paper_x11-5.onnx``,
``paper_x11-3.onnx``).
:func:`list_models` (``srvo sr --list``) says which sizes each serves.

Precision: ``"fp32"``; ``"int8"`` = the shipped ``*.int8.onnx`` QDQ file, which exists only
where it lost < 0.05 dB PSNR against fp32 on held-out frames (the export gate); ``"bf16"`` =
OpenVINO's bf16 hint, on CPUs with native bf16 only; ``"auto"`` = the best shipped variant
that passed the gate: int8 where shipped (faster than fp32 in most cells of
``bench/results/sr_table1.md``, a CPU without VNNI, and 1.8× on an AMX one), else fp32.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from srvo.errors import ModelOutputError, SrvoError
from srvo.frames import unit_float_from_frame
from srvo.limits import check_image_size
from srvo.sr.backends import (
    fastest_session,
    open_session,
    read_metadata,
    resolve_backend,
)
from srvo.sr.baselines import CLASSICAL_METHODS, bicubic_upsample, classical_sr, to_uint8

__all__ = [
    "LEARNED_METHODS",
    "METHODS",
    "WEIGHTS_DIR",
    "ModelEntry",
    "ModelInfo",
    "ModelLoadError",
    "OnnxModel",
    "SuperResolver",
    "check_output_size",
    "list_models",
    "served_sizes",
    "shipped_files",
    "shipped_model",
]

logger = logging.getLogger(__name__)

WEIGHTS_DIR = Path(__file__).with_name("weights")
"""Where the shipped ONNX models live."""
_SHIPPED: dict[str, dict[Fraction | None, str]] = {
    "paper": {
        None: "paper.onnx",
        Fraction(11, 5): "paper_x11-5.onnx",
        Fraction(11, 3): "paper_x11-3.onnx",
    },
    "fast": {Fraction(11, 5): "fast_x11-5.onnx", Fraction(11, 3): "fast_x11-3.onnx"},
    "rt": {Fraction(11, 5): "rt_x11-5.onnx", Fraction(11, 3): "rt_x11-3.onnx"},
}
LEARNED_METHODS: tuple[str, ...] = tuple(
    name
    for name, files in _SHIPPED.items()
    if any((WEIGHTS_DIR / f).is_file() for f in files.values())
)
"""Shipped learned methods (``--method`` names that need no ``--model``)."""
METHODS: tuple[str, ...] = (*CLASSICAL_METHODS, *LEARNED_METHODS, "onnx")
"""Every ``--method``; ``onnx`` needs an explicit model file."""
SR_PRECISIONS: tuple[str, ...] = ("auto", "fp32", "int8", "bf16")
"""``SuperResolver(precision=...)`` values."""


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

    def serves(self) -> str:
        """Which sizes the model serves, in words."""
        if self.scale is None:
            return "any LR size to any output size (bicubic pre-upsampling)"
        s = self.scale
        return f"scale {s} only: input sides multiples of {s.denominator}, output = input × {s}"


def file_precision(precision: str) -> str:
    """The shipped file a precision runs: ``"auto"`` / ``"int8"`` choose among the files,
    ``"fp32"`` and ``"bf16"`` (a compute hint) run the fp32 file."""
    return precision if precision in ("auto", "int8") else "fp32"


def _int8_name(name: str) -> str:
    return name.removesuffix(".onnx") + ".int8.onnx"


def _shipped_scales(method: str) -> list[Fraction | None]:
    """The scales ``method`` has a shipped file for (``None``: a scale-free model)."""
    return [s for s, name in _SHIPPED.get(method, {}).items() if (WEIGHTS_DIR / name).is_file()]


def served_sizes(method: str) -> str:
    """The sizes a shipped learned ``method`` serves, in words (for errors and ``--list``).

    >>> served_sizes("bicubic")
    'any input size to any output size'
    """
    scales = _shipped_scales(method)
    if method in CLASSICAL_METHODS or None in scales:
        return "any input size to any output size"
    parts = [
        f"{_fraction_text(s)} with input sides multiples of {s.denominator}"
        for s in scales
        if s is not None
    ]
    return "only " + "; ".join(parts) if parts else "nothing (no shipped file)"


def check_output_size(method: str, size: tuple[int, int]) -> None:
    """Fails early when no shipped file of a fixed-scale ``method`` can produce ``size``.

    An input ``w x h`` reaches ``size`` at scale ``num/den`` when its sides are multiples of
    ``den`` and ``size = (w·num/den, h·num/den)``, i.e. when both output sides are multiples of
    ``num``. Classical methods and scale-free models accept any size.

    Raises:
        ValueError: ``size`` is served by none of the method's shipped scales (the message
            names the sizes it serves).
    """
    scales = _shipped_scales(method)
    if method in CLASSICAL_METHODS or not scales or None in scales:
        return
    width, height = size
    if any(s is not None and width % s.numerator == 0 == height % s.numerator for s in scales):
        return
    raise ValueError(
        f"{method!r} cannot produce {width}x{height}: it serves {served_sizes(method)}. "
        f"The classical methods ({', '.join(CLASSICAL_METHODS)}) and 'paper' take any size."
    )


def shipped_model(
    method: str,
    lr_size: tuple[int, int] | None,
    size: tuple[int, int],
    *,
    precision: str = "fp32",
    weights: Path = WEIGHTS_DIR,
) -> Path:
    """The shipped ONNX file for ``method`` at ``lr_size → size``.

    Args:
        method: A shipped method.
        lr_size: Input ``(width, height)`` (``None``: any; only for scale-free models).
        size: Output ``(width, height)``.
        precision: ``"fp32"``, ``"int8"`` (the gated QDQ file; an error if none was shipped)
            or ``"auto"`` (int8 where shipped, else fp32).
        weights: The folder holding the files (default: the installed weights).

    Raises:
        ValueError: Not a shipped method, no shipped model for that scale, no int8 file.
        FileNotFoundError: The file is missing from the installation.
    """
    if method not in _SHIPPED:
        raise ValueError(f"no shipped weights for {method!r}; shipped: {LEARNED_METHODS}")
    table = _SHIPPED[method]
    scale = None
    if lr_size is not None:
        scale = Fraction(size[0], lr_size[0])
        if Fraction(size[1], lr_size[1]) != scale:
            scale = None  # no per-scale file fits: the scale-free one, or an error naming sizes
    if lr_size is not None and scale is None and None not in table:
        raise ValueError(
            f"no shipped {method!r} model for {lr_size[0]}x{lr_size[1]} -> {size[0]}x{size[1]}: "
            f"it serves {served_sizes(method)}"
        )
    specific = table.get(scale) if scale is not None else None
    if specific is not None and (weights / specific).is_file():
        name = specific  # a model fine-tuned for this scale
    elif None in table:
        name = table[None]
    else:
        if lr_size is None:
            raise ValueError(f"{method!r} needs the input size to pick a model")
        raise ValueError(
            f"no shipped {method!r} model for {lr_size[0]}x{lr_size[1]} -> "
            f"{size[0]}x{size[1]}: it serves {served_sizes(method)}"
        )
    if precision in ("int8", "auto"):
        quantised = weights / _int8_name(name)
        if quantised.is_file():
            return quantised
        if precision == "int8":
            raise ValueError(f"no int8 {method!r} model passed the 0.05 dB gate for {name}")
    path = weights / name
    if not path.is_file():
        raise FileNotFoundError(f"shipped model missing: {path}")
    return path


def shipped_files(
    method: str,
    lr_sizes: Sequence[tuple[int, int]],
    size: tuple[int, int],
    *,
    precision: str = "fp32",
    weights: Path = WEIGHTS_DIR,
) -> dict[tuple[int, int], Path]:
    """The file :func:`shipped_model` picks for each of ``lr_sizes`` (for tables and benches).

    Sizes with no file in ``weights`` (or, for ``precision="int8"``, no gated int8 file) are
    left out, so the one rule of :data:`_SHIPPED` decides which copy serves which size
    everywhere.
    """
    out: dict[tuple[int, int], Path] = {}
    for lr_size in lr_sizes:
        try:
            out[lr_size] = shipped_model(
                method, lr_size, size, precision=precision, weights=weights
            )
        except (ValueError, FileNotFoundError):
            continue
    return out


@dataclass(frozen=True)
class ModelEntry:
    """One row of :func:`list_models`.

    Attributes:
        method: ``--method`` name.
        kind: ``"classical"`` or ``"learned"``.
        serves: Sizes served, in words.
        files: Shipped files (``name (precision)``), empty for classical methods.
    """

    method: str
    kind: str
    serves: str
    files: tuple[str, ...] = ()

    def __str__(self) -> str:
        files = f"  [{', '.join(self.files)}]" if self.files else ""
        return f"{self.method:16s} {self.kind:9s} {self.serves}{files}"


def _fraction_text(s: Fraction) -> str:
    for w, h in ((320, 240), (192, 144)):
        if Fraction(704, w) == s and Fraction(528, h) == s:
            return f"×{s} ({w}x{h} → 704x528)"
    return f"×{s}"


def list_models() -> list[ModelEntry]:
    """Every method with the sizes it serves (what ``srvo sr --list`` prints)."""
    rows = [
        ModelEntry(m, "classical", "any input size to any output size") for m in CLASSICAL_METHODS
    ]
    for method in LEARNED_METHODS:
        table = _SHIPPED[method]
        files, scales = [], []
        for scale, name in table.items():
            if not (WEIGHTS_DIR / name).is_file():
                continue
            files.append(f"{name} (fp32)")
            if (WEIGHTS_DIR / _int8_name(name)).is_file():
                files.append(f"{_int8_name(name)} (int8)")
            if scale is not None:
                scales.append(scale)
        if None in table and (WEIGHTS_DIR / table[None]).is_file():
            tuned = ", ".join(_fraction_text(s) for s in scales)
            serves = "any input size to any output size (bicubic pre-upsampling)"
            if tuned:
                serves += f"; fine-tuned copy for {tuned}"
        else:
            serves = served_sizes(method)
        rows.append(ModelEntry(method, "learned", serves, tuple(files)))
    rows.append(ModelEntry("onnx", "learned", "what the --model file's srvo.scale says"))
    return rows


def files_for_sizes(
    paths: Sequence[str | Path],
    lr_sizes: Sequence[tuple[int, int]],
    hr_size: tuple[int, int],
) -> dict[tuple[int, int], Path]:
    """Which of several model files serves each low-resolution size (for benches' ``--model``).

    A fixed-scale (``"lr"``) file serves the sizes its ``srvo.scale`` maps to ``hr_size``. A
    scale-free file alone serves every size; several scale-free files are taken in the order
    given, the k-th for ``lr_sizes[k]`` (``paper.onnx,paper_x11-3.onnx``: one per size, the
    way the shipped ``paper`` is used). A fixed-scale file wins over a scale-free one.

    Raises:
        ValueError: No file serves one of ``lr_sizes``, or a file has a scale none of them
            has (a likely mix-up of files).
    """
    infos = [(Path(p), OnnxModel(p).info.scale) for p in paths]
    free = [p for p, s in infos if s is None]
    out: dict[tuple[int, int], Path] = {}
    if len(free) == 1:
        out = dict.fromkeys(lr_sizes, free[0])
    else:
        out = dict(zip(lr_sizes, free, strict=False))
    for path, scale in infos:
        if scale is None:
            continue
        sizes = [
            size
            for size in lr_sizes
            if Fraction(hr_size[0], size[0]) == scale == Fraction(hr_size[1], size[1])
        ]
        if not sizes:
            raise ValueError(f"{path}: scale {scale} maps none of {list(lr_sizes)} to {hr_size}")
        out.update(dict.fromkeys(sizes, path))
    missing = [size for size in lr_sizes if size not in out]
    if missing:
        raise ValueError(f"no file among {[str(p) for p in paths]} serves {missing}")
    return out


class OnnxModel:
    """One exported SR model on an inference backend.

    Args:
        path: The ``.onnx`` file.
        threads: Intra-op threads (the physical cores you can spare).
        spinning: Let idle worker threads spin-wait (onnxruntime; faster alone, wasteful when
            sharing).
        providers: onnxruntime execution providers (default: CUDA when usable, then CPU).
        backend: ``"onnxruntime"``, ``"openvino"`` or ``"auto"``: with ``output_size``
            given, the fastest installed backend measured at the model's input shape
            (:func:`srvo.sr.backends.fastest_session`), else onnxruntime.
        precision: ``"fp32"`` or ``"bf16"`` (OpenVINO on bf16 hardware).
        output_size: ``(width, height)`` the model will produce (what ``"auto"`` times).

    Raises:
        FileNotFoundError: No such file.
        ModelLoadError: The file is not a readable ONNX model with one ``(1, 1, h, w)`` input.
        ImportError: The backend is not installed.
        ValueError: Unknown backend or precision.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        threads: int = 1,
        spinning: bool = False,
        providers: list[str] | None = None,
        backend: str = "onnxruntime",
        precision: str = "fp32",
        output_size: tuple[int, int] | None = None,
    ) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"no such model file: {self.path}")
        if threads < 1:
            raise ValueError(f"threads must be at least 1, got {threads}")
        name = resolve_backend(backend)  # "auto" -> the fallback, refined below
        try:
            meta, self.input_name, shape = read_metadata(self.path)
        except Exception as error:  # onnxruntime raises its own unrelated types
            raise ModelLoadError(f"{self.path}: not a loadable ONNX model ({error})") from error
        if len(shape) != 4:
            raise ModelLoadError(f"{self.path}: expected one (1, 1, h, w) input")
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
        self.timings: dict[str, float] = {}
        """Seconds per run of each backend that ``"auto"`` measured (empty otherwise)."""
        self.session: Any
        try:
            probe = self.probe_shape(output_size) if output_size is not None else None
            if backend == "auto" and probe is not None and providers is None:
                self.session, self.timings = fastest_session(
                    self.path, probe, threads=threads, spinning=spinning, precision=precision
                )
                name = self.session.backend
            elif name == "onnxruntime" and providers is not None:
                from srvo.sr.backends import OnnxruntimeSession

                if precision != "fp32":
                    raise ValueError(f"precision {precision!r} needs backend='openvino'")
                self.session = OnnxruntimeSession(
                    self.path, threads=threads, spinning=spinning, providers=providers
                )
            else:
                self.session = open_session(
                    self.path,
                    backend=name,
                    threads=threads,
                    spinning=spinning,
                    precision=precision,
                )
        except ValueError:
            raise
        except Exception as error:  # backends raise their own unrelated types
            raise ModelLoadError(f"{self.path}: {name} cannot load it ({error})") from error
        self.backend: str = name
        self.precision = "int8" if meta.get("srvo.precision") == "int8-qdq" else precision

    def input_shape(self, size: tuple[int, int]) -> tuple[int, int, int, int] | None:
        """The network input shape for output ``(width, height)`` (``None``: none gives it)."""
        width, height = size
        if self.info.input_kind == "hr":
            return (1, 1, height, width)
        scale = self.info.scale
        assert scale is not None
        w, h = Fraction(width) / scale, Fraction(height) / scale
        if w.denominator != 1 or h.denominator != 1:
            return None
        return (1, 1, int(h), int(w))

    def probe_shape(self, size: tuple[int, int]) -> tuple[int, int, int, int] | None:
        """What ``"auto"`` times: the input for ``size`` at half its sides (a quarter of the
        work; both backends scale alike), kept a multiple of the scale's denominator."""
        shape = self.input_shape(size)
        if shape is None:
            return None
        step = self.info.scale.denominator if self.info.scale is not None else 1
        h, w = (max(step, shape[k] // 2 // step * step) for k in (2, 3))
        return (1, 1, h, w)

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
                    f"{self.path.name} serves scale {scale} only (sides must be multiples of "
                    f"{den}): a {w}x{h} input cannot give {width}x{height}"
                )
            x = lr
        out = self.session.run(np.ascontiguousarray(x[None, None], dtype=np.float32))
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
        size: Output ``(width, height)``; any size for the classical methods and ``paper``,
            the model's scale times the input for ``fast``/``rt`` (see :func:`list_models`).
        model: An exported ``.onnx`` file (required for ``"onnx"``; overrides the shipped
            weights of a learned method).
        threads: Backend threads.
        spinning: Allow spin-waiting threads (onnxruntime).
        backend: ``"auto"`` (the fastest installed), ``"onnxruntime"`` or ``"openvino"``.
        precision: One of :data:`SR_PRECISIONS` (see the module docstring); ``"auto"`` and
            ``"int8"`` choose among shipped files, so an explicit ``model`` runs as it is.

    Raises:
        ValueError: Unknown method, backend or precision, or a bad size.
        ImportError: The backend is not installed.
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
        backend: str = "auto",
        precision: str = "auto",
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
        if precision not in SR_PRECISIONS:
            raise ValueError(f"unknown precision {precision!r}; expected one of {SR_PRECISIONS}")
        if threads < 1:
            raise ValueError(f"threads must be at least 1, got {threads}")
        self.method = method
        self.size = size
        self.threads = threads
        self.spinning = spinning
        self.precision = precision
        if method not in CLASSICAL_METHODS and backend != "auto":
            resolve_backend(backend)  # fail early: unknown or not installed
        self.backend = backend
        self._model_path = Path(model) if model is not None else None
        self._models: dict[Path, OnnxModel] = {}
        if self._model_path is not None:
            self._load(self._model_path)  # fail early on a bad file
        elif method == "paper":
            self._load(shipped_model("paper", None, size, precision=self._file_precision))
        else:
            check_output_size(method, size)  # fail early, naming the sizes it serves

    @property
    def _file_precision(self) -> str:
        return file_precision(self.precision)

    def _load(self, path: Path) -> OnnxModel:
        if path not in self._models:
            compute = "bf16" if self.precision == "bf16" else "fp32"
            self._models[path] = OnnxModel(
                path,
                threads=self.threads,
                spinning=self.spinning,
                backend=self.backend,
                precision=compute,
                output_size=self.size,
            )
        return self._models[path]

    def model_for(self, lr_size: tuple[int, int]) -> OnnxModel | None:
        """The ONNX model used for ``lr_size`` inputs (``None`` for classical methods)."""
        if self.method in CLASSICAL_METHODS:
            return None
        path = self._model_path or shipped_model(
            self.method, lr_size, self.size, precision=self._file_precision
        )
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
