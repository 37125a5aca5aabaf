"""Inference backends for exported SR models: onnxruntime (CPU or CUDA) and OpenVINO.

A backend turns one ``.onnx`` file into a callable session: float32 ``(1, 1, h, w)`` in, float32
``(1, 1, H, W)`` out. Both read the same file, so a shipped model is one file whatever runs it.

- ``"onnxruntime"``: full graph optimisation, ``threads`` intra-op threads, no spin-waiting by
  default (so it shares the CPU with odometry). The CUDA execution provider comes first when
  onnxruntime has it (the ``onnxruntime-gpu`` wheel, extra ``srvo[gpu]``) *and* a GPU answers;
  otherwise the CPU provider.
- ``"openvino"`` (extra ``srvo[openvino]``): the CPU plugin, latency hint, one stream,
  ``threads`` inference threads, no core pinning. One compiled model per input shape (static
  shapes plan better than dynamic ones). ``precision="bf16"`` sets the inference-precision hint
  and is refused on CPUs without native bf16 (OpenVINO would silently run fp32 there).
  int8 is a property of the file (the shipped ``*.int8.onnx`` QDQ models), not of the backend.

``"auto"``: onnxruntime when it can use a GPU; otherwise, with more than one CPU backend
installed, :func:`fastest_session` *measures*: it opens the model on each backend, times one
warm-up and :data:`PROBE_RUNS` runs on a random input (``SuperResolver`` uses the shape the
model will see at half its sides, a quarter of the work), and keeps the fastest (the choice is
cached per file, shape, threads and precision for the process). Which backend wins depends on
the model and the CPU (see ``bench/results/sr_table1.md``), so no fixed ranking would be
right. Measuring costs about ``(1 + PROBE_RUNS) / 2`` full-size inferences once, at load
time. Without a known input shape, ``"auto"`` means onnxruntime (the default dependency).
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "BACKENDS",
    "PRECISIONS",
    "BackendSession",
    "OnnxruntimeSession",
    "OpenVinoSession",
    "available_backends",
    "cpu_flags",
    "cuda_available",
    "fastest_session",
    "native_bf16",
    "open_session",
    "ort_providers",
    "read_metadata",
    "resolve_backend",
]

logger = logging.getLogger(__name__)

BACKENDS: tuple[str, ...] = ("onnxruntime", "openvino")
"""Backend names ``SuperResolver(backend=...)`` accepts besides ``"auto"``."""
PRECISIONS: tuple[str, ...] = ("fp32", "bf16")
"""Compute precisions a backend can be asked for (int8 comes from the model file)."""
PROBE_RUNS = 2
"""Timed runs per backend when ``"auto"`` measures (after one warm-up)."""
_CHOSEN: dict[tuple[str, float, tuple[int, ...], int, str], str] = {}


class BackendSession(Protocol):
    """What :class:`srvo.sr.infer.OnnxModel` needs from a backend."""

    backend: str
    device: str
    precision: str

    def run(self, x: NDArray[np.float32]) -> NDArray[np.float32]:
        """Runs the model on a contiguous ``(1, 1, h, w)`` float32 input."""
        ...


def _installed(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


@functools.cache
def cpu_flags() -> frozenset[str]:
    """The CPU feature flags of ``/proc/cpuinfo`` (empty where there is none)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return frozenset()
    for line in text.splitlines():
        if line.startswith("flags"):
            return frozenset(line.partition(":")[2].split())
    return frozenset()


def native_bf16() -> bool:
    """Whether the CPU computes bf16 natively (AVX512-BF16 or AMX-BF16)."""
    return bool({"avx512_bf16", "amx_bf16"} & cpu_flags())


@functools.cache
def cuda_available() -> bool:
    """onnxruntime has the CUDA execution provider and a CUDA device answers."""
    if not _installed("onnxruntime"):
        return False
    import onnxruntime as ort

    if "CUDAExecutionProvider" not in ort.get_available_providers():
        return False
    import ctypes

    for name in ("libcuda.so.1", "libcuda.so"):  # the driver, not the toolkit
        try:
            lib = ctypes.CDLL(name)
        except OSError:
            continue
        count = ctypes.c_int(0)
        if lib.cuInit(0) == 0 and lib.cuDeviceGetCount(ctypes.byref(count)) == 0:
            return count.value > 0
    return False


def available_backends() -> tuple[str, ...]:
    """The installed backends, in :data:`BACKENDS` order."""
    return tuple(b for b in BACKENDS if _installed(b))


def resolve_backend(name: str = "auto") -> str:
    """The backend ``name`` stands for (``"auto"``: see the module docstring).

    Raises:
        ValueError: Unknown name.
        ImportError: The named backend is not installed.
    """
    if name == "auto":
        installed = available_backends()
        if not installed:
            raise ImportError("no SR backend installed: pip install onnxruntime")
        return installed[0]
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}; expected 'auto' or one of {BACKENDS}")
    if not _installed(name):
        extra = "openvino" if name == "openvino" else "gpu"
        raise ImportError(f"backend {name!r} is not installed (pip install srvo[{extra}])")
    return name


def ort_providers() -> list[str]:
    """onnxruntime execution providers in order: CUDA when :func:`cuda_available`, then CPU."""
    providers = ["CUDAExecutionProvider"] if cuda_available() else []
    providers.append("CPUExecutionProvider")
    return providers


def _ort_options(threads: int, spinning: bool) -> Any:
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


def read_metadata(path: Path) -> tuple[dict[str, str], str, list[int | str | None]]:
    """The model's ``metadata_props``, its one input's name and shape (an unoptimised
    onnxruntime session: cheap).

    Raises:
        RuntimeError / onnxruntime errors: Not a loadable model.
        ValueError: Not exactly one input.
    """
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    so.intra_op_num_threads = 1
    so.log_severity_level = 3
    session = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
    inputs = session.get_inputs()
    if len(inputs) != 1:
        raise ValueError(f"expected one input, found {len(inputs)}")
    meta = dict(session.get_modelmeta().custom_metadata_map)
    return meta, str(inputs[0].name), list(inputs[0].shape)


class OnnxruntimeSession:
    """An onnxruntime session (CUDA provider first when :func:`cuda_available`).

    Args:
        path: The ``.onnx`` file.
        threads: Intra-op threads.
        spinning: Let idle threads spin-wait.
        providers: Execution providers (default: CUDA when usable, then CPU).
    """

    backend = "onnxruntime"
    precision = "fp32"

    def __init__(
        self,
        path: Path,
        *,
        threads: int = 1,
        spinning: bool = False,
        providers: list[str] | None = None,
    ) -> None:
        import onnxruntime as ort

        if providers is None:
            providers = ort_providers()
        self.session = ort.InferenceSession(
            str(path), _ort_options(threads, spinning), providers=providers
        )
        self.device = "cuda" if self.session.get_providers()[0].startswith("CUDA") else "cpu"
        inputs = self.session.get_inputs()
        if len(inputs) != 1 or len(inputs[0].shape) != 4:
            raise ValueError("expected one (1, 1, h, w) input")
        self.input_name: str = inputs[0].name

    def run(self, x: NDArray[np.float32]) -> NDArray[np.float32]:
        """Runs the model on a contiguous ``(1, 1, h, w)`` float32 input."""
        out = self.session.run(None, {self.input_name: x})[0]
        return np.asarray(out, np.float32)


class OpenVinoSession:
    """An OpenVINO CPU model, compiled once per input shape.

    Args:
        path: The ``.onnx`` file.
        threads: Inference threads.
        precision: ``"fp32"`` or ``"bf16"`` (the inference-precision hint).

    Raises:
        ValueError: ``bf16`` on a CPU without native bf16, or an unknown precision.
    """

    backend = "openvino"
    device = "cpu"

    def __init__(self, path: Path, *, threads: int = 1, precision: str = "fp32") -> None:
        import openvino as ov  # type: ignore[import-untyped]  # no stubs shipped

        if precision not in PRECISIONS:
            raise ValueError(f"unknown precision {precision!r}; expected one of {PRECISIONS}")
        if precision == "bf16" and not native_bf16():
            raise ValueError("bf16 needs a CPU with AVX512-BF16 or AMX (this one has neither)")
        self.precision = precision
        self._core = ov.Core()
        self._model = self._core.read_model(str(path))
        if len(self._model.inputs) != 1:
            raise ValueError("expected one (1, 1, h, w) input")
        self._config: dict[str, Any] = {
            "PERFORMANCE_HINT": "LATENCY",
            "NUM_STREAMS": 1,
            "INFERENCE_NUM_THREADS": threads,
            "ENABLE_CPU_PINNING": False,
            "INFERENCE_PRECISION_HINT": "bf16" if precision == "bf16" else "f32",
        }
        self._compiled: dict[tuple[int, ...], Callable[[NDArray[np.float32]], Any]] = {}

    def _request(self, shape: tuple[int, ...]) -> Callable[[NDArray[np.float32]], Any]:
        if shape not in self._compiled:
            model = self._model.clone()
            model.reshape(list(shape))
            compiled = self._core.compile_model(model, "CPU", self._config)
            request = compiled.create_infer_request()

            def infer(x: NDArray[np.float32]) -> Any:
                request.infer([x], share_inputs=True)
                return request.get_output_tensor(0).data

            self._compiled[shape] = infer
        return self._compiled[shape]

    def run(self, x: NDArray[np.float32]) -> NDArray[np.float32]:
        """Runs the model on a contiguous ``(1, 1, h, w)`` float32 input."""
        out = self._request(tuple(x.shape))(x)
        return np.array(out, np.float32, copy=True)  # the request owns its output buffer


def _time_session(session: BackendSession, x: NDArray[np.float32]) -> float:
    import time

    session.run(x)  # warm-up: allocation, planning (and compilation for OpenVINO)
    best = math.inf
    for _ in range(PROBE_RUNS):
        t0 = time.perf_counter()
        session.run(x)
        best = min(best, time.perf_counter() - t0)
    return best


def fastest_session(
    path: Path,
    shape: tuple[int, ...],
    *,
    threads: int = 1,
    spinning: bool = False,
    precision: str = "fp32",
) -> tuple[BackendSession, dict[str, float]]:
    """The fastest installed backend for ``path`` at input ``shape`` (see the module docstring).

    Returns:
        The chosen session and the measured seconds per run of each backend tried (empty when
        the choice was cached or there was nothing to choose).
    """
    if cuda_available():
        return OnnxruntimeSession(path, threads=threads, spinning=spinning), {}
    names = [b for b in available_backends() if precision == "fp32" or b == "openvino"]
    if not names:
        raise ImportError(f"no installed backend runs precision {precision!r}")
    key = (str(path.resolve()), path.stat().st_mtime, tuple(shape), threads, precision)
    if len(names) == 1 or key in _CHOSEN:
        name = _CHOSEN.get(key, names[0])
        return open_session(path, backend=name, threads=threads, spinning=spinning,
                            precision=precision), {}  # fmt: skip
    x = np.random.default_rng(0).random(shape, dtype=np.float32)
    timings: dict[str, float] = {}
    best: tuple[float, BackendSession] | None = None
    for name in names:
        session = open_session(
            path, backend=name, threads=threads, spinning=spinning, precision=precision
        )
        timings[name] = _time_session(session, x)
        if best is None or timings[name] < best[0]:
            best = (timings[name], session)
    assert best is not None
    _CHOSEN[key] = best[1].backend
    logger.info("auto backend for %s %s: %s (%s)", path.name, shape, best[1].backend, timings)
    return best[1], timings


def open_session(
    path: Path,
    *,
    backend: str = "auto",
    threads: int = 1,
    spinning: bool = False,
    precision: str = "fp32",
) -> BackendSession:
    """A session for ``path`` on ``backend`` (``"auto"``: :func:`resolve_backend`).

    Raises:
        ValueError: Unknown backend or precision, bf16 without hardware, bf16 on onnxruntime.
        ImportError: The backend is not installed.
    """
    name = resolve_backend(backend)
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; expected one of {PRECISIONS}")
    if name == "openvino":
        return OpenVinoSession(path, threads=threads, precision=precision)
    if precision != "fp32":
        raise ValueError(f"precision {precision!r} needs backend='openvino'")
    return OnnxruntimeSession(path, threads=threads, spinning=spinning)
