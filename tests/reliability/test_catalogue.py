"""The bad-input catalogue: every command and the Python API, fed what a hostile user would.

Each case asserts the exit code (CLI) or exception type (API), that the message names what is
wrong (a regex on stderr / the exception text), that no traceback reaches the user, that the
command-line messages speak of ``--overwrite`` (never the Python keyword) and that no input or
earlier output changed (SHA-256 of every file in the work folder, before and after).
"""

from __future__ import annotations

import re
import shutil
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest

from srvo.cli import main
from srvo.errors import (
    InvalidFrameError,
    ModelOutputError,
    OutputExistsError,
    SequenceFormatError,
    SrvoError,
    UnsafeOutputError,
)
from srvo.eval.errors import TrajectoryFormatError

Prepare = Callable[[Path], None]


# --- mutations of the work folder (``t/seq`` is a valid 48x36, 3-frame srvo render) ----------


def _edit_line(rel: str, line: int, text: str) -> Prepare:
    def prepare(t: Path) -> None:
        path = t / rel
        lines = path.read_text().splitlines()
        lines[line - 1] = text
        path.write_text("\n".join(lines) + "\n")

    return prepare


def _append_line(rel: str, text: str) -> Prepare:
    def prepare(t: Path) -> None:
        with (t / rel).open("a") as handle:
            handle.write(text + "\n")

    return prepare


def _write(rel: str, data: bytes | str) -> Prepare:
    def prepare(t: Path) -> None:
        path = t / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(data, str):
            path.write_text(data)
        else:
            path.write_bytes(data)

    return prepare


def _both(*steps: Prepare) -> Prepare:
    def prepare(t: Path) -> None:
        for step in steps:
            step(t)

    return prepare


def _unrelated_folder(rel: str) -> Prepare:
    return _write(f"{rel}/thesis.tex", "months of work, not written by srvo\n")


def _copy_seq(rel: str) -> Prepare:
    def prepare(t: Path) -> None:
        shutil.copytree(t / "seq", t / rel)

    return prepare


def _rename_frame(old: str, new: str) -> Prepare:
    def prepare(t: Path) -> None:
        (t / "seq" / "images" / old).rename(t / "seq" / "images" / new)

    return prepare


def _zip_images(corrupt: bool) -> Prepare:
    def prepare(t: Path) -> None:
        images = t / "seq" / "images"
        archive = t / "seq" / "images.zip"
        with zipfile.ZipFile(archive, "w", zipfile.ZIP_STORED) as z:
            for png in sorted(images.iterdir()):
                z.write(png, png.name)
        shutil.rmtree(images)
        if corrupt:  # flip bytes inside the first member's data: a CRC error on read
            data = bytearray(archive.read_bytes())
            offset = data.index(b"IDAT") + 8
            data[offset : offset + 8] = bytes(8)
            archive.write_bytes(bytes(data))

    return prepare


def _zero_vignette(t: Path) -> None:
    vignette = np.full((36, 48), 65535, np.uint16)
    vignette[5, 7] = 0
    cv2.imwrite(str(t / "seq" / "vignette.png"), vignette)


def _tum(rel: str, rows: list[str]) -> Prepare:
    return _write(rel, "# timestamp tx ty tz qx qy qz qw\n" + "\n".join(rows) + "\n")


_GOOD_ROWS = [f"{i * 0.1:.1f} {i * 0.1} 0 0 0 0 0 1" for i in range(12)]


def _trajectories(est_rows: list[str]) -> Prepare:
    return _both(_tum("gt.txt", _GOOD_ROWS), _tum("est.txt", est_rows))


# --- CLI cases ----------------------------------------------------------------------------


@dataclass(frozen=True)
class CliCase:
    """One command line (``{t}`` is the work folder), its exit code and stderr regex."""

    id: str
    argv: tuple[str, ...]
    code: int
    message: str
    prepare: Prepare | None = None


def _cli(
    case_id: str, argv: str, code: int, message: str, prepare: Prepare | None = None
) -> CliCase:
    return CliCase(case_id, tuple(argv.split()), code, message, prepare)


_SYNTH = "synth {t}/new --size 48x36 --frames 2"
_DEGRADE = "degrade {t}/seq {t}/low --size 24x18"
_SR = "sr {t}/seq {t}/up --size 96x72 --method bicubic"
_ATE = "ate {t}/gt.txt {t}/est.txt"
_TRAIN = "train {t} {t}/run"
_T1 = "experiment table1 {t}"

CLI_CASES = [
    # synth: options by range (argparse rejects, never replaces) and unsafe outputs.
    _cli("synth-frames-zero", f"{_SYNTH} --frames 0", 2, r"--frames: 0 is out of range"),
    _cli("synth-frames-negative", f"{_SYNTH} --frames -3", 2, r"--frames: -3 is out of range"),
    _cli("synth-frames-text", f"{_SYNTH} --frames many", 2, r"expected an integer, got 'many'"),
    _cli("synth-size-huge", "synth {t}/new --size 100000x100000", 2, r"over the limit"),
    _cli("synth-size-side", "synth {t}/new --size 20000x16", 2, r"20000x16 is over the limit"),
    _cli("synth-size-zero", "synth {t}/new --size 0x10", 2, r"size must be positive"),
    _cli("synth-size-garbage", "synth {t}/new --size big", 2, r"WIDTHxHEIGHT.*'big'"),
    _cli("synth-size-tiny", "synth {t}/new --size 8x8", 1, r"at least 16x16, got 8x8"),
    _cli("synth-fps-zero", f"{_SYNTH} --fps 0", 2, r"--fps: 0 is out of range"),
    _cli("synth-fps-nan", f"{_SYNTH} --fps nan", 2, r"--fps: expected a finite number"),
    _cli("synth-stops-nan", f"{_SYNTH} --exposure-stops nan", 2, r"--exposure-stops: .*finite"),
    _cli("synth-stops-inf", f"{_SYNTH} --exposure-stops inf", 2, r"--exposure-stops: .*finite"),
    _cli("synth-exposure-negative", f"{_SYNTH} --exposure-ms -1", 2, r"--exposure-ms: -1 is out"),
    _cli("synth-exposure-too-long", f"{_SYNTH} --exposure-ms 50", 1, r"50.0 ms does not fit"),
    _cli("synth-vignette-one", f"{_SYNTH} --vignette 1", 2, r"--vignette: 1 is out of range"),
    _cli("synth-blur-zero", f"{_SYNTH} --blur-samples 0", 2, r"--blur-samples: 0 is out"),
    _cli("synth-speed-zero", f"{_SYNTH} --speed 0", 2, r"--speed: 0 is out of range"),
    _cli("synth-seed-negative", f"{_SYNTH} --seed -1", 2, r"--seed: -1 is out of range"),
    _cli("synth-scene-unknown", f"{_SYNTH} --scene moon", 2, r"invalid choice: 'moon'"),
    _cli("synth-format-unknown", f"{_SYNTH} --format bmp", 2, r"invalid choice: 'bmp'"),
    _cli(
        "synth-exists", "synth {t}/seq --size 48x36 --frames 2", 1, r"seq exists \(use --overwrite"
    ),
    _cli(
        "synth-overwrite-foreign",
        "synth {t}/mine --size 48x36 --frames 2 --overwrite",
        1,
        r"mine exists but was not written by srvo",
        _unrelated_folder("mine"),
    ),
    _cli(
        "synth-out-is-file",
        "synth {t}/notes.txt --size 48x36 --frames 2 --overwrite",
        1,
        r"notes.txt exists and is not a folder",
        _write("notes.txt", "keep me"),
    ),
    _cli(
        "synth-parent-is-file",
        "synth {t}/notes.txt/new --size 48x36 --frames 2",
        1,
        r"notes.txt is a file, not a folder",
        _write("notes.txt", "keep me"),
    ),
    # degrade: the source is never deleted, unrelated folders are never deleted.
    _cli("degrade-onto-source", "degrade {t}/seq {t}/seq --overwrite", 1, r"seq is the input"),
    _cli("degrade-onto-parent", "degrade {t}/seq {t} --overwrite", 1, r"contains the input"),
    _cli("degrade-into-source", "degrade {t}/seq {t}/seq/low", 1, r"is inside the input"),
    _cli("degrade-missing", "degrade {t}/nope {t}/low", 1, r"sequence folder not found: .*nope"),
    _cli("degrade-noise-two", f"{_DEGRADE} --noise 2", 2, r"--noise: 2 is out of range"),
    _cli("degrade-noise-nan", f"{_DEGRADE} --noise nan", 2, r"--noise: expected a finite"),
    _cli("degrade-size-huge", "degrade {t}/seq {t}/low --size 99999x99999", 2, r"over the limit"),
    _cli("degrade-camera-unknown", f"{_DEGRADE} --camera potato", 2, r"invalid choice: 'potato'"),
    _cli("degrade-aspect-unknown", f"{_DEGRADE} --aspect squash", 2, r"invalid choice: 'squash'"),
    _cli(
        "degrade-exists",
        "degrade {t}/seq {t}/low --size 24x18",
        1,
        r"low exists \(use --overwrite",
        _copy_seq("low"),
    ),
    _cli(
        "degrade-overwrite-foreign",
        f"{_DEGRADE} --overwrite",
        1,
        r"low exists but was not written by srvo",
        _unrelated_folder("low"),
    ),
    _cli(
        "camera-raw-size-huge",
        _DEGRADE,
        1,
        r"camera.txt:2: size: 100000x100000 is over the limit",
        _edit_line("seq/camera.txt", 2, "100000 100000"),
    ),
    _cli(
        "camera-output-size-huge",
        _DEGRADE,
        1,
        r"camera.txt:4: size: 100000x100000 is over",
        _both(
            _edit_line("seq/camera.txt", 3, "crop"),
            _edit_line("seq/camera.txt", 4, "100000 100000"),
        ),
    ),
    _cli(
        "camera-negative-cx",
        _DEGRADE,
        1,
        r"camera.txt:1: principal point must not be negative",
        _edit_line("seq/camera.txt", 1, "Pinhole 28.8 28.8 -3 -2 0"),
    ),
    _cli(
        "camera-zero-focal",
        _DEGRADE,
        1,
        r"camera.txt:1: focal lengths must be positive",
        _edit_line("seq/camera.txt", 1, "Pinhole 0 28.8 23.5 17.5 0"),
    ),
    _cli(
        "camera-nan",
        _DEGRADE,
        1,
        r"camera.txt:1: non-finite value",
        _edit_line("seq/camera.txt", 1, "Pinhole nan 28.8 23.5 17.5 0"),
    ),
    _cli(
        "camera-missing",
        _DEGRADE,
        1,
        r"seq: not a known sequence layout: expected TUM monoVO \(times.txt, camera.txt",
        lambda t: (t / "seq" / "camera.txt").unlink(),
    ),
    _cli(
        "times-decreasing",
        _DEGRADE,
        1,
        r"times.txt:\d+: .*increase",
        _edit_line("seq/times.txt", 3, "2 0.0 10.0"),
    ),
    _cli(
        "times-count",
        _DEGRADE,
        1,
        r"times.txt: 4 timestamps for 3 images",
        _append_line("seq/times.txt", "3 10.0 10.0"),
    ),
    _cli(
        "vignette-zero-pixel",
        _DEGRADE,
        1,
        r"vignette.png: vignette is zero at 1 pixels",
        _zero_vignette,
    ),
    _cli(
        "frames-ambiguous",
        _DEGRADE,
        1,
        r"'00001.png' and '1.png' are ambiguous",
        _write("seq/images/1.png", b""),
    ),
    _cli(
        "frame-corrupt",
        _DEGRADE,
        1,
        r"images/00001.png: unreadable image",
        _write("seq/images/00001.png", b"\x89PNG not really"),
    ),
    _cli(
        "frame-wrong-size",
        _DEGRADE,
        1,
        r"00002.png: image is 10x10, camera.txt says 48x36",
        lambda t: cv2.imwrite(str(t / "seq/images/00002.png"), np.zeros((10, 10), np.uint8)),
    ),
    _cli(
        "zip-not-a-zip",
        _DEGRADE,
        1,
        r"images.zip: not a valid zip archive",
        _both(lambda t: shutil.rmtree(t / "seq" / "images"), _write("seq/images.zip", b"PK nope")),
    ),
    _cli(
        "zip-crc-error",
        _DEGRADE,
        1,
        r"images.zip/00000.png: cannot read from zip",
        _zip_images(True),
    ),
    _cli(
        "groundtruth-repeated-stamp",
        _DEGRADE,
        1,
        r"groundtruth.txt:\d+: timestamp .* does not increase",
        _append_line("seq/groundtruth.txt", "0.0 0 0 0 0 0 0 1"),
    ),
    _cli(
        "groundtruth-not-unit",
        _DEGRADE,
        1,
        r"groundtruth.txt:\d+: quaternion .* norm 2",
        _append_line("seq/groundtruth.txt", "99.0 0 0 0 0 0 0 2"),
    ),
    _cli(
        "frame-png-header-huge",
        _DEGRADE,
        1,
        r"00001.png: PNG header: 100000x100000 is over the limit",
        _write(
            "seq/images/00001.png",
            b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + (100000).to_bytes(4, "big") * 2 + bytes(20),
        ),
    ),
    # info
    _cli("info-missing", "info {t}/nope", 1, r"sequence folder not found: .*nope"),
    _cli(
        "info-file", "info {t}/notes.txt", 1, r"sequence folder not found", _write("notes.txt", "x")
    ),
    _cli(
        "info-huge-output",
        "info {t}/seq",
        1,
        r"camera.txt:4: size: 100000x100000",
        _both(
            _edit_line("seq/camera.txt", 3, "crop"),
            _edit_line("seq/camera.txt", 4, "100000 100000"),
        ),
    ),
    # sr
    _cli("sr-onto-source", "sr {t}/seq {t}/seq --method bicubic --overwrite", 1, r"is the input"),
    _cli("sr-into-source", "sr {t}/seq {t}/seq/up --method bicubic", 1, r"is inside the input"),
    _cli("sr-size-huge", "sr {t}/seq {t}/up --size 70000x70000", 2, r"over the limit"),
    _cli("sr-threads-zero", f"{_SR} --threads 0", 2, r"--threads: 0 is out of range"),
    _cli("sr-method-unknown", "sr {t}/seq {t}/up --method magic", 2, r"invalid choice: 'magic'"),
    _cli("sr-onnx-no-model", "sr {t}/seq {t}/up --method onnx", 1, r"needs a model file"),
    _cli(
        "sr-model-missing",
        "sr {t}/seq {t}/up --method onnx --model {t}/m.onnx",
        1,
        r"no such model file: .*m.onnx",
    ),
    _cli(
        "sr-model-corrupt",
        "sr {t}/seq {t}/up --method onnx --model {t}/m.onnx",
        1,
        r"m.onnx: not a loadable ONNX model",
        _write("m.onnx", b"\x08\x07garbage" * 10),
    ),
    _cli("sr-exists", _SR, 1, r"up exists \(use --overwrite", _copy_seq("up")),
    _cli(
        "sr-overwrite-foreign",
        f"{_SR} --overwrite",
        1,
        r"not written by srvo",
        _unrelated_folder("up"),
    ),
    # suite
    _cli("suite-unknown", "suite huge {t}/s", 2, r"invalid choice: 'huge'"),
    _cli("suite-frames-zero", "suite tiny {t}/s --frames 0", 2, r"--frames: 0 is out of range"),
    _cli("suite-exists", "suite tiny {t}/seq --frames 2", 1, r"seq exists \(use --overwrite"),
    _cli(
        "suite-overwrite-foreign",
        "suite tiny {t}/s --frames 2 --overwrite",
        1,
        r"s exists but was not written by srvo",
        _unrelated_folder("s"),
    ),
    # ate / rpe: trajectories are validated at the edge and every message names file and line.
    _cli(
        "ate-missing",
        "ate {t}/gt.txt {t}/nope.txt",
        1,
        r"not found: .*nope.txt",
        _tum("gt.txt", _GOOD_ROWS),
    ),
    _cli(
        "ate-decreasing",
        _ATE,
        1,
        r"est.txt:5: timestamp 0.1 does not increase \(line 4 has 0.2\)",
        _trajectories(
            ["0.0 0 0 0 0 0 0 1", "0.1 1 0 0 0 0 0 1", "0.2 2 0 0 0 0 0 1", "0.1 3 0 0 0 0 0 1"]
        ),
    ),
    _cli(
        "ate-repeated",
        _ATE,
        1,
        r"est.txt:3: timestamp 0.0 does not increase",
        _trajectories(["0.0 0 0 0 0 0 0 1", "0.0 1 0 0 0 0 0 1"]),
    ),
    _cli(
        "ate-not-unit",
        _ATE,
        1,
        r"est.txt:2: quaternion .* norm 0.5",
        _trajectories(["0.0 0 0 0 0 0 0 0.5"]),
    ),
    _cli("ate-short-row", _ATE, 1, r"est.txt:2: expected 8 entries", _trajectories(["0.0 0 0 0"])),
    _cli("ate-nan", _ATE, 1, r"est.txt:2: expected finite", _trajectories(["0.0 nan 0 0 0 0 0 1"])),
    _cli("ate-empty", _ATE, 1, r"est.txt: no poses", _trajectories([])),
    _cli("ate-completeness", f"{_ATE} --min-completeness 2", 2, r"--min-completeness: 2 is out"),
    _cli("ate-max-diff-negative", f"{_ATE} --max-diff -1", 2, r"--max-diff: -1 is out of range"),
    _cli("ate-max-diff-nan", f"{_ATE} --max-diff nan", 2, r"--max-diff: expected a finite"),
    _cli("ate-align-unknown", f"{_ATE} --align umeyama", 2, r"invalid choice: 'umeyama'"),
    _cli(
        "rpe-delta-zero", "rpe {t}/gt.txt {t}/est.txt --delta 0", 2, r"--delta: 0 is out of range"
    ),
    # train (argparse runs before torch is imported)
    _cli("train-batch-zero", f"{_TRAIN} --batch-size 0", 2, r"--batch-size: 0 is out of range"),
    _cli("train-device-tpu", f"{_TRAIN} --device tpu", 2, r"--device: expected cpu, cuda"),
    _cli("train-holdout-zero", f"{_TRAIN} --holdout-every 0", 2, r"--holdout-every: 0 is out"),
    _cli("train-lr-zero", f"{_TRAIN} --lr 0", 2, r"--lr: 0 is out of range"),
    _cli("train-epochs-zero", f"{_TRAIN} --epochs 0", 2, r"--epochs: 0 is out of range"),
    _cli("train-noise-range", f"{_TRAIN} --noise-range 0.5 2", 2, r"--noise-range: 2 is out"),
    _cli("train-patch-tiny", f"{_TRAIN} --patch 2", 2, r"--patch: 2 is out of range"),
    _cli("train-workers-negative", f"{_TRAIN} --workers -1", 2, r"--workers: -1 is out of range"),
    # experiment table1
    _cli(
        "table1-empty-weights",
        f"{_T1} --weights {{t}}/w",
        1,
        r"--weights .*w: no .onnx models",
        lambda t: (t / "w").mkdir(),
    ),
    _cli("table1-missing-weights", f"{_T1} --weights {{t}}/w", 1, r"--weights folder not found"),
    _cli("table1-threads-zero", f"{_T1} --threads 0", 2, r"--threads: 0 is out of range"),
    _cli("table1-holdout-zero", f"{_T1} --holdout-every 0", 2, r"--holdout-every: 0 is out"),
    _cli("table1-frames-zero", f"{_T1} --frames-per-sequence 0", 2, r"--frames-per-sequence: 0"),
    # export and demo
    _cli(
        "export-calib-zero", "export {t}/c.pt {t}/m.onnx --calib-frames 0", 2, r"--calib-frames: 0"
    ),
    _cli("demo-frames-zero", "demo --out {t}/demo --frames 0", 2, r"--frames: 0 is out of range"),
]


def _run(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exit_:  # argparse
        return int(exit_.code or 0)


@pytest.mark.parametrize("case", CLI_CASES, ids=[c.id for c in CLI_CASES])
def test_cli_case(
    case: CliCase,
    work: Path,
    capsys: pytest.CaptureFixture[str],
    checksums: Callable[[Path], dict[str, str]],
) -> None:
    if case.prepare is not None:
        case.prepare(work)
    before = checksums(work)
    code = _run([a.replace("{t}", str(work)) for a in case.argv])
    err = capsys.readouterr().err
    assert code == case.code, err
    assert re.search(case.message, err), err
    assert "Traceback" not in err
    assert "overwrite=True" not in err
    assert checksums(work) == before


# --- cases that need torch (training and checkpoints); one import for the group -------------


TORCH_CASES = [
    _cli(
        "train-existing-run",
        "train {t}/seq {t}/runs/a --epochs 1",
        1,
        r"runs/a exists \(use --overwrite",
        _write("runs/a/best.pt", b"weeks of training"),
    ),
    _cli(
        "train-overwrite-foreign-run",
        "train {t}/seq {t}/runs/a --epochs 1 --overwrite",
        1,
        r"a exists but was not written by srvo",
        _write("runs/a/best.pt", b"weeks of training"),
    ),
    _cli("train-run-is-data", "train {t} {t} --overwrite", 1, r"is the input"),
    _cli("train-run-in-data", "train {t} {t}/seq/run", 1, r"is inside the input"),
    _cli(
        "train-resume-and-overwrite",
        f"{_TRAIN} --resume {{t}}/last.pt --overwrite",
        1,
        r"exclude each other",
    ),
    _cli("export-missing", "export {t}/c.pt {t}/m.onnx", 1, r"no such checkpoint: .*c.pt"),
    _cli(
        "export-garbage",
        "export {t}/c.pt {t}/m.onnx",
        1,
        r"c.pt: not a readable srvo checkpoint",
        _write("c.pt", b"definitely not a zip"),
    ),
]


@pytest.mark.parametrize("case", TORCH_CASES, ids=[c.id for c in TORCH_CASES])
def test_torch_cli_case(
    case: CliCase,
    work: Path,
    capsys: pytest.CaptureFixture[str],
    checksums: Callable[[Path], dict[str, str]],
) -> None:
    pytest.importorskip("torch")
    test_cli_case(case, work, capsys, checksums)
    assert "weights_only=False" not in capsys.readouterr().err


# --- Python API ----------------------------------------------------------------------------


@dataclass(frozen=True)
class ApiCase:
    """One call, the exception type it must raise and a regex on its message."""

    id: str
    call: Callable[[Path], object]
    error: type[BaseException]
    message: str
    prepare: Prepare | None = None


def _sr(frame: object, method: str = "bicubic") -> object:
    from srvo.sr import SuperResolver

    return SuperResolver(method, size=(96, 72))(frame)  # type: ignore[arg-type]


def _camera(width: int, height: int) -> object:
    from srvo._srvo import Camera

    return Camera(width, height, 100.0, 100.0, 10.0, 10.0)


def _nan_model(path: Path) -> None:
    """An 'hr' ONNX model that multiplies its input by NaN."""
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper

    x = helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 1, "h", "w"])
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 1, "h", "w"])
    nan = helper.make_tensor("nan", TensorProto.FLOAT, [], [float("nan")])
    graph = helper.make_graph(
        [helper.make_node("Mul", ["x", "nan"], ["y"])], "nan", [x], [y], [nan]
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    helper.set_model_props(model, {"srvo.input_kind": "hr", "srvo.arch": "nan"})
    onnx.save(model, str(path))


def _read_tum(t: Path) -> object:
    from srvo.eval import read_tum

    return read_tum(t / "est.txt")


def _sequence(t: Path) -> object:
    from srvo.data.sequence import Sequence

    return Sequence(t / "seq")


def _writer(t: Path, **kwargs: object) -> object:
    from srvo.data.sequence import Sequence, SequenceWriter

    cal = Sequence(t / "seq").calibration
    return SequenceWriter(t / kwargs.pop("out", "seq"), cal, **kwargs)  # type: ignore[arg-type]


def _writer_nan_stamp(t: Path) -> None:
    from srvo.data.sequence import Sequence, SequenceWriter

    cal = Sequence(t / "seq").calibration
    writer = SequenceWriter(t / "new", cal)
    try:
        writer.add(np.zeros((36, 48), np.uint8), float("nan"))
    finally:
        writer.abort()


def _degrade(t: Path, out: str, **kwargs: object) -> object:
    from srvo.data.degrade import DegradeConfig, degrade_sequence

    return degrade_sequence(t / "seq", t / out, DegradeConfig(24, 18), **kwargs)  # type: ignore[arg-type]


API_CASES = [
    ApiCase(
        "sr-nan-frame",
        lambda t: _sr(np.full((36, 48), np.nan, np.float32)),
        InvalidFrameError,
        r"1728 non-finite values",
    ),
    ApiCase(
        "sr-inf-frame",
        lambda t: _sr(np.full((36, 48), np.inf)),
        InvalidFrameError,
        r"non-finite values \(first inf at x=0, y=0\)",
    ),
    ApiCase(
        "sr-float-over-255",
        lambda t: _sr(np.full((36, 48), 300.0, np.float32)),
        InvalidFrameError,
        r"values span \[300, 300\], expected \[0, 255\].*photometric=False",
    ),
    ApiCase(
        "sr-float-negative",
        lambda t: _sr(np.full((36, 48), -1.0, np.float32)),
        InvalidFrameError,
        r"values span \[-1, -1\].*0-255 scale",
    ),
    ApiCase(
        "sr-int16-frame",
        lambda t: _sr(np.zeros((36, 48), np.int16)),
        InvalidFrameError,
        r"expected uint8 or float32/float64, got int16",
    ),
    ApiCase(
        "sr-colour-frame",
        lambda t: _sr(np.zeros((36, 48, 3), np.uint8)),
        InvalidFrameError,
        r"2-D \(H, W\) grey frame, got shape \(36, 48, 3\)",
    ),
    ApiCase(
        "sr-list-frame",
        lambda t: _sr([[0, 1], [2, 3]]),
        TypeError,
        r"expected a numpy array, got list",
    ),
    ApiCase(
        "sr-frame-too-wide",
        lambda t: _sr(np.zeros((1, 20000), np.uint8)),
        InvalidFrameError,
        r"20000x1 is over the limit",
    ),
    ApiCase(
        "sr-model-nan-output",
        lambda t: __import__("srvo.sr", fromlist=["SuperResolver"]).SuperResolver(
            "onnx", model=t / "nan.onnx", size=(96, 72)
        )(np.zeros((36, 48), np.uint8)),
        ModelOutputError,
        r"nan.onnx: the model produced 6912 NaN",
        lambda t: _nan_model(t / "nan.onnx"),
    ),
    ApiCase(
        "camera-2-to-62",
        lambda t: _camera(1 << 62, 1 << 62),
        ValueError,
        r"image size 4611686018427387904x4611686018427387904 is empty or over the limit",
    ),
    ApiCase(
        "camera-100000",
        lambda t: _camera(100_000, 100_000),
        ValueError,
        r"100000x100000 is empty or over the limit \(16384 a side",
    ),
    ApiCase(
        "read-tum-decreasing",
        _read_tum,
        TrajectoryFormatError,
        r"est.txt:3: timestamp 0.5 does not increase",
        _tum("est.txt", ["1.0 0 0 0 0 0 0 1", "0.5 0 0 0 0 0 0 1"]),
    ),
    ApiCase(
        "read-tum-not-unit",
        _read_tum,
        TrajectoryFormatError,
        r"est.txt:2: quaternion qx qy qz qw has norm 1.1",
        _tum("est.txt", ["1.0 0 0 0 0 0 0 1.1"]),
    ),
    ApiCase(
        "sequence-ambiguous-names",
        _sequence,
        SequenceFormatError,
        r"'00002.png' and '2.png' are ambiguous",
        _write("seq/images/2.png", b""),
    ),
    ApiCase(
        "writer-exists",
        lambda t: _writer(t),
        OutputExistsError,
        r"seq exists \(pass overwrite=True",
    ),
    ApiCase(
        "writer-foreign",
        lambda t: _writer(t, out="x", overwrite=True),
        UnsafeOutputError,
        r"not written by srvo",
        _unrelated_folder("x"),
    ),
    ApiCase(
        "writer-nan-stamp",
        _writer_nan_stamp,
        ValueError,
        r"frame 0: timestamp must be finite, got nan",
    ),
    ApiCase(
        "degrade-onto-source",
        lambda t: _degrade(t, "seq", overwrite=True),
        UnsafeOutputError,
        r"is the input",
    ),
    ApiCase(
        "degrade-inside-source",
        lambda t: _degrade(t, "seq/x"),
        UnsafeOutputError,
        r"is inside the input",
    ),
    ApiCase(
        "synth-config-nan-stops",
        lambda t: (
            __import__("srvo.data.synth", fromlist=["SynthConfig"])
            .SynthConfig(exposure_stops=float("nan"))
            .validate()
        ),
        ValueError,
        r"exposure_stops must be in \[0, 10\], got nan",
    ),
    ApiCase(
        "split-holdout-zero",
        lambda t: __import__("srvo.sr.pairs", fromlist=["split_sequences"]).split_sequences([t], 0),
        ValueError,
        r"holdout_every must be >= 1, got 0",
    ),
]


@pytest.mark.parametrize("case", API_CASES, ids=[c.id for c in API_CASES])
def test_api_case(case: ApiCase, work: Path, checksums: Callable[[Path], dict[str, str]]) -> None:
    if case.prepare is not None:
        case.prepare(work)
    before = checksums(work)
    with pytest.raises(case.error) as info:
        case.call(work)
    assert re.search(case.message, str(info.value)), str(info.value)
    assert checksums(work) == before


def test_error_classes_are_rooted_and_user_errors_are_builtin_too() -> None:
    for cls in (InvalidFrameError, UnsafeOutputError, SequenceFormatError):
        assert issubclass(cls, SrvoError) and issubclass(cls, ValueError)
    assert issubclass(OutputExistsError, SrvoError) and issubclass(
        OutputExistsError, FileExistsError
    )
    assert issubclass(ModelOutputError, SrvoError)


def test_catalogue_size() -> None:
    assert len(CLI_CASES) + len(TORCH_CASES) + len(API_CASES) >= 80


def test_debug_shows_the_traceback(work: Path) -> None:
    with pytest.raises(UnsafeOutputError, match="is the input"):
        main(["--debug", "degrade", str(work / "seq"), str(work / "seq"), "--overwrite"])
