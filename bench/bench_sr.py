"""SR benchmark: the paper's Table 1 on held-out synthetic sequences, plus the issue's targets.

Run: ``python bench/bench_sr.py DATA`` where DATA is the folder of training sequences the
shipped weights were trained on (see ``python/srvo/sr/weights/MODEL_CARD.md``; every fifth
sequence is held out). For 320×240 → 704×528 and 192×144 → 704×528 it measures PSNR, SSIM and
ms per frame (onnxruntime, fp32 and int8 where shipped, ``--threads`` intra-op threads) for
noisy bicubic, switching median + bicubic / Lanczos, the ``paper`` network and our fast model,
and checks the "done when" targets. ``--torch`` adds the PyTorch timing of the paper network
at 704×528 (fp32, and bf16 channels-last) for scale. Results go to ``bench/results/sr_*.md``
and ``.csv``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import shlex
import statistics
import sys
import time
from pathlib import Path

from srvo.sr.infer import WEIGHTS_DIR
from srvo.sr.metrics import default_shave
from srvo.sr.pairs import LR_SIZES, find_sequences, iter_test_pairs, scale_of, split_sequences
from srvo.sr.table1 import MethodSpec, Row, default_methods, evaluate, markdown, write_csv

RESULTS = Path(__file__).resolve().parent / "results"
PAPER_GAIN_DB = 4.4  # the paper's proposed-minus-bicubic PSNR at 320×240 (34.41 − 30.00)


def _pick(rows: list[Row], size: tuple[int, int], prefix: str, precision: str) -> Row | None:
    for r in rows:
        if r.lr_size == size and r.label.startswith(prefix) and r.precision == precision:
            return r
    return None


def checks(rows: list[Row]) -> list[str]:
    """The issue's "done when" targets, one line each, PASS/FAIL with the numbers."""
    out = []
    for size in ((320, 240), (192, 144)):
        tag = f"{size[0]}×{size[1]}"
        bic = _pick(rows, size, "bicubic", "-")
        med = _pick(rows, size, "switching median + bicubic", "-")
        paper = _pick(rows, size, "paper", "fp32")
        fast = _pick(rows, size, "fast", "fp32")
        if bic is None or med is None or paper is None or fast is None:
            out.append(f"- {tag}: missing rows, no check")
            continue
        gain = paper.psnr - bic.psnr
        if size == (320, 240):
            ok = gain >= PAPER_GAIN_DB
            out.append(
                f"- {tag}: paper gain over noisy bicubic {gain:+.2f} dB "
                f"(target ≥ +{PAPER_GAIN_DB}): {'PASS' if ok else 'FAIL'}"
            )
        else:
            out.append(f"- {tag}: paper gain over noisy bicubic {gain:+.2f} dB (no target)")
        ok = fast.psnr >= paper.psnr
        out.append(
            f"- {tag}: fast PSNR {fast.psnr:.2f} vs paper {paper.psnr:.2f} dB "
            f"(target ≥): {'PASS' if ok else 'FAIL'}"
        )
        ratio = paper.ms / fast.ms
        out.append(
            f"- {tag}: fast {fast.ms:.1f} ms vs paper {paper.ms:.1f} ms per frame = "
            f"{ratio:.1f}× less (target ≥ 5×): {'PASS' if ratio >= 5 else 'FAIL'}"
        )
        for r in (paper, fast):
            margin = r.psnr - med.psnr
            out.append(
                f"- {tag}: {r.label} beats switching median + bicubic by {margin:+.2f} dB "
                f"(target ≥ +1): {'PASS' if margin >= 1 else 'FAIL'}"
            )
    return out


def ungated_paper_int8(data: Path, out: Path) -> tuple[MethodSpec, str]:
    """int8 QDQ of the shipped paper model kept whatever the gate says (for its timing)."""
    from srvo.sr.quantize import quantize_int8

    train, test = split_sequences(find_sequences(data))
    size = (320, 240)
    calib = [p.lr for p in iter_test_pairs(train, size, seed=7, frames_per_sequence=2)][:16]
    check = [(p.lr, p.hr) for p in iter_test_pairs(test, size, frames_per_sequence=3)]
    report = quantize_int8(
        WEIGHTS_DIR / "paper.onnx",
        out,
        calib,
        check,
        shave=default_shave(scale_of(size)),
        exclude_first_last=True,
        keep_failed=True,
    )
    verdict = "passes" if report.kept else "fails"
    line = (
        f"- paper int8 QDQ (first/last conv fp32, MinMax): {report.psnr_int8:.3f} dB vs fp32 "
        f"{report.psnr_fp32:.3f} dB at 320×240 ({-report.loss_db:+.3f} dB): {verdict} the "
        "0.05 dB gate, so it is not shipped; timed below for reference."
    )
    spec = MethodSpec(
        "paper (Eq. 5-6), int8 not shipped",
        "onnx",
        tuple((s, out) for s in ((320, 240), (192, 144))),
        "int8",
    )
    return spec, line


def torch_timing(repeats: int = 3) -> list[str]:
    """PyTorch ms per 704×528 frame of the paper network (fp32; bf16 channels-last)."""
    import torch

    from srvo.sr.models import PaperNet

    torch.set_num_threads(1)
    net = PaperNet().eval()
    x = torch.rand(1, 1, 528, 704)
    lines = []
    for name in ("fp32", "bf16 channels-last"):
        model, inp = net, x
        if name != "fp32":
            model = net.to(memory_format=torch.channels_last)
            inp = x.to(memory_format=torch.channels_last)
        times = []
        with torch.no_grad(), torch.autocast("cpu", torch.bfloat16, enabled=name != "fp32"):
            model(inp)
            for _ in range(repeats):
                t0 = time.perf_counter()
                model(inp)
                times.append(time.perf_counter() - t0)
        lines.append(f"- PyTorch paper net, {name}: {1e3 * statistics.median(times):.0f} ms")
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("data", type=Path, help="folder of sequences (every fifth held out)")
    parser.add_argument("--frames-per-sequence", type=int, default=10)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--torch", action="store_true", help="also time the paper net in torch")
    parser.add_argument("--name", default="sr_table1", help="results file stem")
    parser.add_argument(
        "--model", action="append", default=[], metavar="LABEL=FILE.onnx", help="extra rows"
    )
    parser.add_argument(
        "--paper-int8", action="store_true", help="also time an ungated int8 paper model"
    )
    args = parser.parse_args()
    _, test = split_sequences(find_sequences(args.data))
    specs = default_methods()
    for item in args.model:
        label, _, file = item.partition("=")
        specs.append(MethodSpec(label, "onnx", tuple((s, Path(file)) for s in LR_SIZES)))
    extra_lines: list[str] = []
    if args.paper_int8:
        import tempfile

        tmp = Path(tempfile.mkdtemp()) / "paper.int8.onnx"
        spec, line = ungated_paper_int8(args.data, tmp)
        specs.append(spec)
        extra_lines.append(line)
    rows = evaluate(
        specs,
        test,
        frames_per_sequence=args.frames_per_sequence,
        threads=args.threads,
    )
    RESULTS.mkdir(exist_ok=True)
    note = (
        f"# SR benchmark ({dt.date.today().isoformat()})\n\n"
        f"`python bench/bench_sr.py {shlex.join(sys.argv[1:])}` on {platform.node()} "
        f"({os.cpu_count()} CPUs, shared with other work: read timings as ratios). Held-out "
        f"sequences: {', '.join(p.name for p in test)}. PSNR/SSIM: Wang 2004 SSIM, uint8 "
        "outputs, shave ceil(scale). ms: median wall time of one SuperResolver call "
        "(uint8 in, uint8 out, onnxruntime CPU EP, no spinning)."
    )
    text = markdown(rows, note=note)
    text += "\n## Targets\n\n" + "\n".join(checks(rows)) + "\n"
    if extra_lines:
        text += "\n## int8\n\n" + "\n".join(extra_lines) + "\n"
    if args.torch:
        text += "\n## PyTorch reference (1 thread)\n\n" + "\n".join(torch_timing()) + "\n"
    (RESULTS / f"{args.name}.md").write_text(text)
    write_csv(rows, RESULTS / f"{args.name}.csv")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
