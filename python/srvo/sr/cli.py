"""``srvo train``, ``srvo export``, ``srvo sr`` and ``srvo experiment table1``.

:func:`add_sr_subcommands` registers them on the main parser; each sets ``func`` to a runner
returning the exit status. torch is imported only by ``train`` and ``export``; ``sr`` and
``experiment`` need only onnxruntime, numpy and OpenCV.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from srvo.cliutil import device, float_range, int_range, positive_int
from srvo.cliutil import parse_size as _size

__all__ = ["add_sr_subcommands", "add_table1_subcommand"]

logger = logging.getLogger(__name__)


def _add_train(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "train",
        help="train a super-resolution model on LR/HR pairs from sequence folders",
        description="Train an SR model (Adam, L2, lr/10 every --lr-step epochs; the paper's "
        "defaults). Launch with torchrun for DistributedDataParallel.",
    )
    p.add_argument("data", type=Path, help="folder of sequence folders (every 5th held out)")
    p.add_argument("out", type=Path, help="run folder for last.pt, best.pt, history.json")
    m = p.add_argument_group("model")
    m.add_argument("--model", default="paper", help="srcnn, vdsr, paper, paper_unshuffle, lr")
    m.add_argument(
        "--model-arg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="constructor argument, repeatable (e.g. features=48, c=0.5)",
    )
    d = p.add_argument_group("data")
    d.add_argument(
        "--lr-size",
        type=_size,
        action="append",
        default=None,
        help="LR size WxH, repeatable (default: 320x240 and 192x144)",
    )
    d.add_argument("--hr-size", type=_size, default=(704, 528))
    d.add_argument(
        "--patch", type=int_range(4, 4096), default=44, help="HR patch side (default 44)"
    )
    d.add_argument("--patches-per-frame", type=int_range(1, 100_000), default=32)
    d.add_argument(
        "--noise", type=float_range(0, 1), default=0.004, help="salt-and-pepper fraction"
    )
    d.add_argument(
        "--noise-range", type=float_range(0, 1), nargs=2, default=None, metavar=("LOW", "HIGH")
    )
    d.add_argument(
        "--degradations",
        choices=("paper", "camera"),
        default="paper",
        help="paper: antialiased bicubic + --noise impulses per frame (default); camera: "
        "per-patch random kernel, blur, sensor noise, JPEG, exposure, 0-1 %% impulses",
    )
    d.add_argument(
        "--photos",
        action="store_true",
        help="also train on the photographs that ship in the installed packages (held-out "
        "ones excluded; needs camera)",
    )
    d.add_argument(
        "--photo-repeat",
        type=positive_int,
        default=4,
        metavar="N",
        help="visits of each training photograph per epoch (default 4)",
    )
    d.add_argument(
        "--augment",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="with --degradations camera: replace a default of srvo.sr.augment.AugmentConfig, "
        "repeatable (e.g. blur_prob=0.25, shot=0,5e-4)",
    )
    d.add_argument("--holdout-every", type=positive_int, default=5)
    d.add_argument(
        "--val-frames", type=int_range(0), default=2, help="per held-out sequence and size"
    )
    d.add_argument("--val-every", type=positive_int, default=1, help="validate every N epochs")
    o = p.add_argument_group("optimisation")
    o.add_argument("--epochs", type=int_range(1, 1_000_000), default=40)
    o.add_argument(
        "--batch-size", type=int_range(1, 65536), default=None, help="default: the paper's"
    )
    o.add_argument("--lr", type=float_range(0, 1, low_open=True), default=1e-4)
    o.add_argument("--lr-step", type=positive_int, default=10)
    o.add_argument("--lr-gamma", type=float_range(0, 1, low_open=True), default=0.1)
    o.add_argument("--loss", choices=("l2", "l1"), default="l2")
    o.add_argument("--amp", choices=("none", "bf16"), default="none")
    o.add_argument("--seed", type=int_range(0), default=0)
    o.add_argument(
        "--resume", type=Path, default=None, help="continue from a last.pt (in the run folder)"
    )
    o.add_argument(
        "--overwrite",
        action="store_true",
        help="delete an existing run folder (one srvo wrote) and start afresh",
    )
    o.add_argument(
        "--init",
        type=Path,
        default=None,
        help="start from the weights of a checkpoint or an exported .onnx file (fine-tune)",
    )
    r = p.add_argument_group("resources")
    r.add_argument(
        "--device",
        type=device,
        default=None,
        help="cpu, cuda or cuda:N (default: cuda when present)",
    )
    r.add_argument(
        "--threads", type=int_range(1, 1024), default=None, help="torch intra-op threads"
    )
    r.add_argument("--workers", type=int_range(0, 256), default=0, help="DataLoader workers")
    r.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_run_train)


def _run_train(args: argparse.Namespace) -> int:
    from srvo.sr.train import TrainConfig, parse_model_args, train

    config = TrainConfig(
        data=str(args.data),
        out=str(args.out),
        model=args.model,
        model_kwargs=parse_model_args(args.model_arg),
        lr_sizes=args.lr_size or [(320, 240), (192, 144)],
        hr_size=args.hr_size,
        patch=args.patch,
        patches_per_frame=args.patches_per_frame,
        noise=args.noise,
        noise_range=tuple(args.noise_range) if args.noise_range else None,
        batch_size=args.batch_size,
        epochs=args.epochs,
        lr=args.lr,
        lr_step=args.lr_step,
        lr_gamma=args.lr_gamma,
        loss=args.loss,
        holdout_every=args.holdout_every,
        val_frames=args.val_frames,
        val_every=args.val_every,
        seed=args.seed,
        amp=args.amp,
        threads=args.threads,
        device=args.device,
        workers=args.workers,
        progress=not args.no_progress,
        degradations=args.degradations,
        photos=args.photos,
        photo_repeat=args.photo_repeat,
        augment=parse_model_args(args.augment),
    )
    result = train(config, resume=args.resume, init=args.init, overwrite=args.overwrite)
    print(
        f"best validation PSNR {result.best_psnr:.3f} dB; checkpoints {result.last}, {result.best}"
    )
    return 0


def _add_export(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "export",
        help="export a training checkpoint to one ONNX file (checked against torch)",
        description="Export CKPT to OUT (dynamic height/width, weights inside the file); fails "
        "if onnxruntime and torch differ by 1e-4 or more. --int8 also writes OUT with .int8.onnx, "
        "kept only if it loses less than 0.05 dB.",
    )
    p.add_argument("checkpoint", type=Path, metavar="CKPT")
    p.add_argument("out", type=Path, metavar="OUT.onnx")
    p.add_argument("--hr-size", type=_size, default=(704, 528))
    q = p.add_argument_group("int8 static quantisation")
    q.add_argument("--int8", action="store_true", help="also write a gated int8 QDQ model")
    q.add_argument("--data", type=Path, default=None, help="sequences for calibration and the gate")
    q.add_argument("--calib-frames", type=positive_int, default=16)
    q.add_argument("--check-frames", type=positive_int, default=4, help="per held-out sequence")
    q.add_argument("--lr-size", type=_size, default=None, help="LR size for an 'hr' model")
    q.add_argument("--keep-io-fp32", action="store_true", help="exclude first/last conv")
    p.set_defaults(func=_run_export)


def _run_export(args: argparse.Namespace) -> int:
    from srvo.sr.export import export_onnx
    from srvo.sr.train import model_from_checkpoint

    model = model_from_checkpoint(args.checkpoint)
    report = export_onnx(model, args.out, hr_size=args.hr_size)
    print(
        f"{report.path}: {report.bytes} bytes, "
        f"max |onnxruntime - torch| = {report.max_abs_diff:.2e}"
    )
    if not args.int8:
        return 0
    if args.data is None:
        raise ValueError("--int8 needs --data (sequences for calibration and the PSNR gate)")
    from srvo.sr.metrics import default_shave
    from srvo.sr.pairs import find_sequences, iter_test_pairs, scale_of, split_sequences
    from srvo.sr.quantize import quantize_int8

    if model.scale is not None:
        den, num = model.scale.denominator, model.scale.numerator
        lr_size = (args.hr_size[0] * den // num, args.hr_size[1] * den // num)
    else:
        lr_size = args.lr_size or (320, 240)
    train_seqs, test_seqs = split_sequences(find_sequences(args.data))
    per_seq = max(1, args.calib_frames // max(1, len(train_seqs)))
    pairs = iter_test_pairs(
        train_seqs, lr_size, hr_size=args.hr_size, seed=7, frames_per_sequence=per_seq
    )
    calib = [p.lr for p in pairs][: args.calib_frames]
    held = iter_test_pairs(
        test_seqs or train_seqs,
        lr_size,
        hr_size=args.hr_size,
        frames_per_sequence=args.check_frames,
    )
    check = [(p.lr, p.hr) for p in held]
    out8 = args.out.with_name(args.out.name.removesuffix(".onnx") + ".int8.onnx")
    q = quantize_int8(
        args.out,
        out8,
        calib,
        check,
        size=args.hr_size,
        shave=default_shave(scale_of(lr_size, args.hr_size)),
        exclude_first_last=args.keep_io_fp32,
    )
    verdict = "kept" if q.kept else "discarded"
    print(
        f"{out8}: int8 {q.psnr_int8:.3f} dB vs fp32 {q.psnr_fp32:.3f} dB "
        f"({-q.loss_db:+.3f}): {verdict}"
    )
    return 0


def _add_sr(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from srvo.data.layouts import add_layout_arguments
    from srvo.sr.backends import BACKENDS
    from srvo.sr.infer import METHODS, SR_PRECISIONS

    p = sub.add_parser(
        "sr",
        help="super-resolve and denoise every frame of a sequence",
        description="Write a copy of SEQ with every frame super-resolved to --size "
        "(intrinsics scaled; times and ground truth carried over). Classical methods serve "
        "any size; --list shows which sizes each learned model serves.",
    )
    p.add_argument("sequence", type=Path, metavar="SEQ", nargs="?")
    p.add_argument("out", type=Path, metavar="OUT", nargs="?")
    p.add_argument("--list", action="store_true", help="list the methods and sizes, then exit")
    add_layout_arguments(p)
    p.add_argument("--method", choices=METHODS, default="paper")
    p.add_argument("--backend", choices=("auto", *BACKENDS), default="auto")
    p.add_argument("--precision", choices=SR_PRECISIONS, default="auto")
    p.add_argument("--size", type=_size, default=(704, 528), help="WxH (default 704x528)")
    p.add_argument("--model", type=Path, default=None, help="an exported .onnx file")
    p.add_argument(
        "--threads", type=int_range(1, 1024), default=1, help="onnxruntime intra-op threads"
    )
    p.add_argument("--spinning", action="store_true", help="let idle threads spin-wait")
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=_run_sr)


def _run_sr(args: argparse.Namespace) -> int:
    if args.list:
        from srvo.sr.infer import list_models

        for entry in list_models():
            print(entry)
        return 0
    if args.sequence is None or args.out is None:
        raise ValueError("srvo sr needs SEQ and OUT (or --list)")
    from srvo.data.layouts import open_from_args
    from srvo.sr.sequence import super_resolve_sequence

    summary = super_resolve_sequence(
        open_from_args(args),
        args.out,
        method=args.method,
        size=args.size,
        model=args.model,
        threads=args.threads,
        spinning=args.spinning,
        overwrite=args.overwrite,
        backend=args.backend,
        precision=args.precision,
    )
    print(summary)
    return 0


def add_table1_subcommand(exp: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Adds ``table1`` to the ``srvo experiment`` subparsers (:mod:`srvo.experiments.cli`)."""
    t = exp.add_parser(
        "table1",
        help="PSNR, SSIM and ms/frame of every SR method on held-out sequences",
        description="The paper's Table 1 on the held-out (every fifth) sequences of DATA.",
    )
    t.add_argument("data", type=Path, help="folder of sequence folders")
    t.add_argument("--out", type=Path, default=Path("out/table1"), help="folder for .md and .csv")
    t.add_argument("--frames-per-sequence", type=positive_int, default=None)
    t.add_argument(
        "--model",
        action="append",
        default=[],
        metavar="LABEL=FILE.onnx",
        help="an extra model row (an 'lr' model applies to its own scale only); repeatable",
    )
    t.add_argument("--weights", type=Path, default=None, help="folder of shipped-style models")
    t.add_argument("--threads", type=int_range(1, 1024), default=1)
    t.add_argument("--seed", type=int_range(0), default=0)
    t.add_argument("--holdout-every", type=positive_int, default=5)
    t.set_defaults(func=_run_table1)


def _run_table1(args: argparse.Namespace) -> int:
    from srvo.sr.infer import WEIGHTS_DIR, OnnxModel
    from srvo.sr.pairs import LR_SIZES, find_sequences, scale_of, split_sequences
    from srvo.sr.table1 import MethodSpec, default_methods, evaluate, write_csv, write_markdown

    if args.weights is not None:
        if not args.weights.is_dir():
            raise FileNotFoundError(f"--weights folder not found: {args.weights}")
        if not any(args.weights.glob("*.onnx")):
            raise FileNotFoundError(f"--weights {args.weights}: no .onnx models in it")
    specs = default_methods(args.weights or WEIGHTS_DIR)
    for item in args.model:
        label, sep, file = item.partition("=")
        if not sep:
            raise ValueError(f"--model must be LABEL=FILE.onnx, got {item!r}")
        info = OnnxModel(file).info
        sizes = [s for s in LR_SIZES if info.scale is None or scale_of(s) == info.scale]
        precision = "int8" if info.extra.get("srvo.precision") == "int8-qdq" else "fp32"
        specs.append(MethodSpec(label, "onnx", tuple((s, Path(file)) for s in sizes), precision))
    _, test = split_sequences(find_sequences(args.data), args.holdout_every)
    rows = evaluate(
        specs,
        test,
        frames_per_sequence=args.frames_per_sequence,
        seed=args.seed,
        threads=args.threads,
    )
    args.out.mkdir(parents=True, exist_ok=True)
    note = (
        f"Held-out sequences: {', '.join(p.name for p in test)}; PSNR/SSIM (Wang 2004) on uint8 "
        f"outputs, shave ceil(scale); ms = median wall time per frame, {args.threads} thread(s)."
    )
    write_markdown(rows, args.out / "table1.md", note=note)
    write_csv(rows, args.out / "table1.csv")
    print((args.out / "table1.md").read_text())
    return 0


def add_sr_subcommands(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Registers ``train``, ``export`` and ``sr`` (``experiment table1``: see
    :func:`add_table1_subcommand`).

    Args:
        subparsers: The result of ``parser.add_subparsers()`` of the main ``srvo`` parser.
    """
    _add_train(subparsers)
    _add_export(subparsers)
    _add_sr(subparsers)
