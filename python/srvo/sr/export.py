"""ONNX export (``srvo export``): one self-contained file, dynamic height and width, checked.

The torch.export-based exporter (``dynamo=True``) writes the graph with ``external_data=False``
so the weights stay inside the ``.onnx`` file (the default would put them in a separate
``.onnx.data``). Height and width are symbolic (even for ``paper_unshuffle``, whose
pixel-unshuffle needs it). The exported file carries ``srvo.*`` metadata (architecture,
constructor arguments, input kind, scale) that :class:`srvo.sr.infer.SuperResolver` reads.

On export the ONNX graph is run by onnxruntime on a frame and compared with torch: the export
fails if the largest absolute difference reaches :data:`MAX_ABS_DIFF` (on the ``[0, 1]``
scale). A :class:`~srvo.sr.models.BlockNet` trained with re-parameterisable branches
(``rep=True``) is folded first (:meth:`~srvo.sr.models.BlockNet.fused`) and the check compares
the folded graph with the model as trained.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import onnx
import torch
from numpy.typing import NDArray
from torch.export import Dim

from srvo.sr.baselines import bicubic_upsample
from srvo.sr.models import BlockNet, SRModel

__all__ = [
    "MAX_ABS_DIFF",
    "ExportReport",
    "OnnxWeights",
    "export_onnx",
    "model_inputs",
    "onnx_weights",
    "probe_frame",
]

logger = logging.getLogger(__name__)

MAX_ABS_DIFF = 1e-4
"""Largest accepted |onnxruntime − torch| on the ``[0, 1]`` scale."""
OPSET = 18


@dataclass(frozen=True)
class ExportReport:
    """What :func:`export_onnx` wrote and measured.

    Attributes:
        path: The ``.onnx`` file.
        bytes: Its size.
        max_abs_diff: Largest |onnxruntime − torch| over the checked inputs.
        checked_shapes: Input shapes that were compared.
    """

    path: Path
    bytes: int
    max_abs_diff: float
    checked_shapes: tuple[tuple[int, ...], ...]


def probe_frame(width: int, height: int, seed: int = 0) -> NDArray[np.uint8]:
    """A deterministic textured uint8 frame with 0.4 % salt-and-pepper (for checks)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float64)
    img = 128 + 60 * np.sin(xx / 7.0) * np.cos(yy / 5.0) + 30 * np.sin((xx + 2 * yy) / 3.0)
    img += rng.normal(0, 8, img.shape)
    out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    flat = out.reshape(-1)
    idx = rng.choice(flat.size, size=round(0.004 * flat.size), replace=False)
    flat[idx[: idx.size // 2]] = 0
    flat[idx[idx.size // 2 :]] = 255
    return np.asarray(out, np.uint8)


def model_inputs(
    model: SRModel, lr: NDArray[np.uint8], hr_size: tuple[int, int]
) -> NDArray[np.float32]:
    """The ``(1, 1, h, w)`` float32 network input for an LR frame (bicubic for ``"hr"``)."""
    if model.input_kind == "hr":
        x = bicubic_upsample(lr, *hr_size)
    else:
        x = lr.astype(np.float32) / np.float32(255.0)
    return np.ascontiguousarray(x[None, None])


@dataclass(frozen=True)
class OnnxWeights:
    """The weights an exported file carries, to train on from a shipped model.

    Attributes:
        arch: ``srvo.arch`` of the file.
        kwargs: ``srvo.kwargs`` (the constructor arguments it was exported with).
        tensors: Every initializer, by name: the exporter names a model's parameters and
            buffers by their ``state_dict`` keys; the rest are graph constants.
    """

    arch: str
    kwargs: dict[str, object]
    tensors: dict[str, torch.Tensor]


def onnx_weights(path: str | Path) -> OnnxWeights:
    """Reads an exported model's weights (``srvo train --init FILE.onnx``).

    Checkpoints of the shipped models are not shipped, only their ONNX files; this lets a
    training run start from one. A file exported from a re-parameterised model (``rep=True``)
    holds the folded weights, which no longer fit the unfolded model: loading them into it
    fails on the shapes.

    Raises:
        FileNotFoundError: No such file.
        ValueError: Not an ONNX file, or one without ``srvo.arch`` metadata.
    """
    from onnx import numpy_helper

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such model file")
    try:
        proto = onnx.load(str(path))
    except Exception as error:  # protobuf raises its own DecodeError
        raise ValueError(f"{path}: not a readable ONNX file ({error})") from error
    meta = {p.key: p.value for p in proto.metadata_props}
    if "srvo.arch" not in meta:
        raise ValueError(f"{path}: no srvo.arch metadata (not exported by srvo export)")
    tensors = {
        t.name: torch.from_numpy(np.array(numpy_helper.to_array(t)))
        for t in proto.graph.initializer
    }
    kwargs = json.loads(meta.get("srvo.kwargs", "{}"))
    return OnnxWeights(meta["srvo.arch"], kwargs, tensors)


def _metadata(model: SRModel) -> dict[str, str]:
    scale = model.scale
    return {
        "srvo.arch": model.arch,
        "srvo.kwargs": json.dumps(model.kwargs, sort_keys=True),
        "srvo.input_kind": model.input_kind,
        "srvo.scale": "" if scale is None else f"{scale.numerator}/{scale.denominator}",
        "srvo.range": "0..1",
    }


def export_onnx(
    model: SRModel,
    out: str | Path,
    *,
    check_frames: list[NDArray[np.uint8]] | None = None,
    hr_size: tuple[int, int] = (704, 528),
    extra_metadata: dict[str, str] | None = None,
) -> ExportReport:
    """Exports ``model`` to a single ONNX file and checks it against torch.

    Args:
        model: The model (put in eval mode, on the CPU).
        out: Output ``.onnx`` path.
        check_frames: uint8 LR frames to compare on (default: two probe frames, 320×240 and
            192×144, or the model's own LR size for ``"lr"`` models).
        hr_size: Output ``(width, height)`` for the check of ``"hr"`` models.
        extra_metadata: More ``metadata_props`` entries.

    Raises:
        ValueError: onnxruntime and torch differ by :data:`MAX_ABS_DIFF` or more.
    """
    import onnxruntime as ort

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    model = model.eval().cpu()
    reference = model  # the check below compares the export with the model as trained
    if isinstance(model, BlockNet):
        model = model.fused()  # re-parameterised branches folded: one conv each
    if model.input_kind == "hr":
        example = torch.zeros(1, 1, 96, 128)
        mult = 2 if model.arch == "paper_unshuffle" else 1
        h = Dim("h", min=8, max=4096)
        w = Dim("w", min=8, max=4096)
        dims = {2: mult * h, 3: mult * w} if mult > 1 else {2: h, 3: w}
    else:
        assert model.scale is not None
        den = model.scale.denominator  # RationalBicubic needs sides that are multiples of den
        example = torch.zeros(1, 1, 12 * den, 16 * den)
        h, w = Dim("h", min=2, max=1024), Dim("w", min=2, max=1024)
        dims = {2: den * h, 3: den * w} if den > 1 else {2: h, 3: w}
    tmp = out.with_name(out.name + ".tmp")
    chatter = io.StringIO()  # the exporter prints its progress to stdout
    with torch.no_grad(), contextlib.redirect_stdout(chatter):
        torch.onnx.export(
            model,
            (example,),
            str(tmp),
            dynamo=True,
            external_data=False,
            opset_version=OPSET,
            input_names=["x"],
            output_names=["y"],
            dynamic_shapes={"x": dims},
            verbose=False,
        )
    proto = onnx.load(str(tmp))
    meta = {**_metadata(model), **(extra_metadata or {})}
    for key, value in meta.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(proto)
    onnx.save(proto, str(tmp))
    if check_frames is None:
        if model.input_kind == "lr":
            assert model.scale is not None
            sizes = [
                (
                    hr_size[0] * model.scale.denominator // model.scale.numerator,
                    hr_size[1] * model.scale.denominator // model.scale.numerator,
                )
            ]
        else:
            sizes = [(320, 240), (192, 144)]
        check_frames = [probe_frame(w, h, seed=i) for i, (w, h) in enumerate(sizes)]
    session = ort.InferenceSession(str(tmp), providers=["CPUExecutionProvider"])
    worst, shapes = 0.0, []
    for frame in check_frames:
        x = model_inputs(model, frame, hr_size)
        with torch.no_grad():
            ref = reference(torch.from_numpy(x)).numpy()
        got = session.run(None, {"x": x})[0]
        if got.shape != ref.shape:
            tmp.unlink()
            raise ValueError(f"ONNX output shape {got.shape} differs from torch {ref.shape}")
        worst = max(worst, float(np.max(np.abs(got - ref))))
        shapes.append(tuple(x.shape))
    if not worst < MAX_ABS_DIFF:
        tmp.unlink()
        raise ValueError(
            f"ONNX export differs from torch by {worst:.3g} (limit {MAX_ABS_DIFF:g}); not written"
        )
    tmp.replace(out)
    logger.debug("%s", chatter.getvalue())
    logger.info("exported %s (%d bytes), max |ort - torch| = %.3g", out, out.stat().st_size, worst)
    return ExportReport(out, out.stat().st_size, worst, tuple(shapes))
