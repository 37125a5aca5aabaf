"""The sequences an experiment runs on: a suite folder (``srvo suite``) or any folder of
sequence folders (TUM monoVO layout, e.g. the TUM monoVO dataset after ``srvo convert``).

A suite's ``manifest.json`` names each clean render (the ground truth and the resolution
study's input) and the low-cost recordings made from it (size, camera preset, seed): Table 2
degrades the render on the fly with exactly those settings, so repeat 0 sees the bytes of the
suite's recorded folder. A plain folder gets the paper's recordings, 320×240 and 192×144 with
0.4 % salt-and-pepper.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from srvo.errors import SequenceFormatError

__all__ = ["PAPER_INPUTS", "InputSpec", "SuiteEntry", "read_sequences"]


@dataclass(frozen=True)
class InputSpec:
    """One low-cost recording of a sequence: sensor size, camera preset and seed."""

    width: int
    height: int
    preset: str
    seed: int


@dataclass(frozen=True)
class SuiteEntry:
    """One clean sequence and its recordings."""

    name: str
    groundtruth: Path
    width: int
    height: int
    inputs: tuple[InputSpec, ...]


PAPER_INPUTS = ((320, 240), (192, 144))
"""The paper's LR sizes."""


def _camera_size(folder: Path) -> tuple[int, int]:
    from srvo.data.camera_file import read_camera_file

    cam = read_camera_file(folder / "camera.txt").camera
    return cam.width, cam.height


def read_sequences(folder: str | Path) -> list[SuiteEntry]:
    """The sequences of ``folder`` (module docstring), sorted by name.

    Raises:
        FileNotFoundError: No such folder, or no sequence in it.
        SequenceFormatError: A malformed manifest.
    """
    root = Path(folder)
    if not root.is_dir():
        raise FileNotFoundError(f"suite folder not found: {root}")
    manifest = root / "manifest.json"
    entries: list[SuiteEntry] = []
    if manifest.is_file():
        try:
            data = json.loads(manifest.read_text())
            for seq in data["sequences"]:
                render = root / seq["groundtruth"]
                inputs = tuple(
                    InputSpec(int(i["width"]), int(i["height"]), str(i["preset"]), int(i["seed"]))
                    for i in seq["inputs"]
                )
                w, h = _camera_size(render)
                entries.append(SuiteEntry(str(seq["name"]), render, w, h, inputs))
        except (KeyError, TypeError, ValueError) as error:
            raise SequenceFormatError(manifest, f"not a suite manifest ({error})") from None
    else:
        folders = sorted(p for p in root.iterdir() if (p / "camera.txt").is_file())
        for k, seq_dir in enumerate(folders):
            w, h = _camera_size(seq_dir)
            inputs = tuple(
                InputSpec(iw, ih, "paper", 1000 * k + j) for j, (iw, ih) in enumerate(PAPER_INPUTS)
            )
            entries.append(SuiteEntry(seq_dir.name, seq_dir, w, h, inputs))
    if not entries:
        raise FileNotFoundError(f"{root}: no manifest.json and no sequence folders in it")
    return sorted(entries, key=lambda e: e.name)
