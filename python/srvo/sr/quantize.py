"""int8 static quantisation of an exported model (onnxruntime QDQ), kept only if it is free.

``quant_pre_process`` (shape inference and graph clean-up), then ``quantize_static`` in QDQ
format with per-channel int8 weights and uint8 activations, calibrated (MinMax) on the network
inputs of real LR frames. Only learned convolutions are quantised: the fixed bicubic resizes
(:class:`srvo.sr.models.RationalBicubic`, weights named ``*resize*``) and every non-Conv op
(switching median, skips) stay fp32; ``exclude_first_last`` also keeps the first and the last
learned convolution in fp32. The result is kept only when its PSNR on held-out frames is within
:data:`MAX_PSNR_LOSS_DB` of the fp32 model's; otherwise the file is deleted and the report says
why. (On CPUs without VNNI, U8S8 can saturate; ``reduce_range`` is the documented remedy.)
"""

from __future__ import annotations

import logging
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from srvo.sr.baselines import bicubic_upsample, to_uint8
from srvo.sr.infer import OnnxModel
from srvo.sr.metrics import psnr

__all__ = ["MAX_PSNR_LOSS_DB", "QuantReport", "quantize_int8"]

logger = logging.getLogger(__name__)

MAX_PSNR_LOSS_DB = 0.05
"""The int8 model is kept only if it loses less PSNR than this."""


@dataclass(frozen=True)
class QuantReport:
    """The outcome of :func:`quantize_int8`.

    Attributes:
        path: The int8 file (deleted when not kept).
        kept: Whether it passed the PSNR gate.
        psnr_fp32: Mean PSNR of the fp32 model on the check pairs.
        psnr_int8: Mean PSNR of the int8 model.
    """

    path: Path
    kept: bool
    psnr_fp32: float
    psnr_int8: float

    @property
    def loss_db(self) -> float:
        """fp32 minus int8 PSNR."""
        return self.psnr_fp32 - self.psnr_int8


class _Reader:
    """Feeds calibration inputs to ``quantize_static`` (a ``CalibrationDataReader``)."""

    def __init__(self, name: str, inputs: list[NDArray[np.float32]]) -> None:
        self._name = name
        self._it: Iterator[NDArray[np.float32]] = iter(inputs)

    def get_next(self) -> dict[str, NDArray[np.float32]] | None:
        x = next(self._it, None)
        return None if x is None else {self._name: x}

    def rewind(self) -> None:  # not needed by MinMax
        pass


def _inputs(
    model: OnnxModel, frames: list[NDArray[np.uint8]], size: tuple[int, int]
) -> list[NDArray[np.float32]]:
    out = []
    for f in frames:
        if model.info.input_kind == "hr":
            x = bicubic_upsample(f, *size)
        else:
            x = f.astype(np.float32) / np.float32(255.0)
        out.append(np.ascontiguousarray(x[None, None]))
    return out


def _mean_psnr(
    model: OnnxModel,
    pairs: list[tuple[NDArray[np.uint8], NDArray[np.uint8]]],
    size: tuple[int, int],
    shave: int,
) -> float:
    scores = []
    for lr, hr in pairs:
        sr = to_uint8(model(lr.astype(np.float32) / np.float32(255.0), size))
        scores.append(psnr(sr, hr, shave=shave))
    return float(np.mean(scores))


def quantize_int8(
    fp32: str | Path,
    out: str | Path,
    calibration: list[NDArray[np.uint8]],
    check_pairs: list[tuple[NDArray[np.uint8], NDArray[np.uint8]]],
    *,
    size: tuple[int, int] = (704, 528),
    shave: int = 0,
    threads: int = 1,
    exclude_first_last: bool = False,
    keep_failed: bool = False,
) -> QuantReport:
    """Quantises ``fp32`` to ``out`` and gates it on PSNR.

    Args:
        fp32: The exported fp32 model.
        out: Where to write the int8 model.
        calibration: uint8 LR frames for calibration (training frames, with noise).
        check_pairs: ``(lr, hr)`` uint8 held-out pairs for the gate.
        size: Output ``(width, height)``.
        shave: Border shave for the gate's PSNR.
        threads: onnxruntime threads for the gate.
        exclude_first_last: Keep the first and the last convolution in fp32.
        keep_failed: Keep the file even when it fails the gate (to measure it; ``kept`` still
            reports the gate).

    Raises:
        ValueError: No calibration frames or check pairs.
    """
    from onnxruntime.quantization import (
        CalibrationMethod,
        QuantFormat,
        QuantType,
        quant_pre_process,
        quantize_static,
    )

    if not calibration or not check_pairs:
        raise ValueError("int8 quantisation needs calibration frames and check pairs")
    out = Path(out)
    ref = OnnxModel(fp32, threads=threads)
    import onnx

    convs = [n for n in onnx.load(str(fp32)).graph.node if n.op_type == "Conv"]
    exclude = [n.name for n in convs if any("resize" in i for i in n.input)]
    learned = [n.name for n in convs if n.name not in exclude]
    if exclude_first_last and learned:
        exclude += [learned[0], learned[-1]]
    with tempfile.TemporaryDirectory() as tmp:
        pre = Path(tmp) / "pre.onnx"
        quant_pre_process(str(fp32), str(pre), skip_symbolic_shape=True)
        reader: Any = _Reader(ref.input_name, _inputs(ref, calibration, size))
        quantize_static(
            str(pre),
            str(out),
            reader,
            quant_format=QuantFormat.QDQ,
            per_channel=True,
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
            calibrate_method=CalibrationMethod.MinMax,
            op_types_to_quantize=["Conv"],
            nodes_to_exclude=exclude,
        )
    proto = onnx.load(str(out))
    src = onnx.load(str(fp32))
    del proto.metadata_props[:]
    for entry in src.metadata_props:
        new = proto.metadata_props.add()
        new.key, new.value = entry.key, entry.value
    new = proto.metadata_props.add()
    new.key, new.value = "srvo.precision", "int8-qdq"
    onnx.save(proto, str(out))
    q = OnnxModel(out, threads=threads)
    p32 = _mean_psnr(ref, check_pairs, size, shave)
    p8 = _mean_psnr(q, check_pairs, size, shave)
    kept = p32 - p8 < MAX_PSNR_LOSS_DB
    if not kept and not keep_failed:
        out.unlink()
        logger.warning(
            "int8 model loses %.3f dB (limit %.2f): not kept", p32 - p8, MAX_PSNR_LOSS_DB
        )
    return QuantReport(out, kept, p32, p8)
