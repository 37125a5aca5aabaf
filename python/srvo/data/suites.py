"""Named, versioned benchmark suites: what every experiment and benchmark runs on.

A suite renders each of its sequences once (the clean render is the ground truth and, for
``ideal``, the input) and records it through camera-model presets at the input sizes. Everything
is deterministic: a suite name, its version and an optional frame-count override fix every byte.
``OUT/manifest.json`` lists each sequence, seed, size and preset, with the folders written;
``OUT/timings.json`` records how long each part took (kept apart so the manifest is
deterministic too).

- ``tiny``: one short low-resolution room for the tests.
- ``ideal``: clean renders at 640×480 and 704×528.
- ``paper``: 704×528 ground truth with 320×240 and 192×144 inputs under the paper's degradation.
- ``hard``: faster motion (~1 m/s) and twice the rotation, under the ``vignette`` and ``mild``
  presets at 704×528, 320×240 and 192×144.
- ``resolution``: the ``ideal`` suite's scenes, seeds and paths rendered once at 1280×960, the
  source of ``srvo experiment resolution`` (Figs. 2, 3): every width of the study, 160 to 1280,
  is then a reduction of a real render, none an upsampling.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

from srvo.data.degrade import DegradeConfig, degrade_sequence
from srvo.data.synth import SynthConfig, synthesize
from srvo.outputs import AtomicDir

__all__ = [
    "SUITES",
    "SUITE_VERSION",
    "Suite",
    "SuiteInput",
    "SuiteSequence",
    "build_suite",
    "suite",
]

SUITE_VERSION = 2
"""Bumped whenever a suite's definition or the renderer's output changes (2: the mip chain of
odd-sized textures keeps their period, commit 23ed92c)."""


@dataclass(frozen=True)
class SuiteInput:
    """One recording of a rendered sequence: sensor size and camera preset."""

    width: int
    height: int
    preset: str

    @property
    def folder(self) -> str:
        """Folder name of this input inside its sequence."""
        return f"{self.width}x{self.height}_{self.preset}"


@dataclass(frozen=True)
class SuiteSequence:
    """One rendered sequence of a suite and the inputs recorded from it."""

    scene: str
    seed: int
    frames: int
    width: int
    height: int
    speed_mps: float | None = None
    rotation_scale: float = 1.0
    inputs: tuple[SuiteInput, ...] = ()

    @property
    def name(self) -> str:
        """Folder name of the sequence."""
        return f"{self.scene}_s{self.seed}_{self.width}x{self.height}"


@dataclass(frozen=True)
class Suite:
    """A named list of sequences."""

    name: str
    description: str
    sequences: tuple[SuiteSequence, ...] = field(default=())
    version: int = SUITE_VERSION


def _grid(
    scenes: tuple[str, ...],
    seeds: tuple[int, ...],
    frames: int,
    sizes: tuple[tuple[int, int], ...],
    inputs: tuple[SuiteInput, ...] = (),
    speed: float | None = None,
    rotation: float = 1.0,
) -> tuple[SuiteSequence, ...]:
    return tuple(
        SuiteSequence(scene, seed, frames, w, h, speed, rotation, inputs)
        for scene in scenes
        for seed in seeds
        for (w, h) in sizes
    )


_LOW = ((320, 240), (192, 144))
SUITES: dict[str, Suite] = {
    "tiny": Suite(
        "tiny",
        "one short 176x132 room with two low-resolution inputs (tests)",
        (
            SuiteSequence(
                "room",
                0,
                12,
                176,
                132,
                None,
                1.0,
                (SuiteInput(88, 66, "paper"), SuiteInput(88, 66, "mild")),
            ),
        ),
    ),
    "ideal": Suite(
        "ideal",
        "clean renders at 640x480 and 704x528",
        _grid(("room", "corridor", "open"), (1, 2, 3), 300, ((640, 480), (704, 528))),
    ),
    "paper": Suite(
        "paper",
        "704x528 ground truth; 320x240 and 192x144 inputs with the paper's degradation",
        _grid(
            ("room", "corridor", "open"),
            (1, 2, 3),
            300,
            ((704, 528),),
            tuple(SuiteInput(w, h, "paper") for w, h in _LOW),
        ),
    ),
    "hard": Suite(
        "hard",
        "~1 m/s and twice the rotation; vignette and mild presets at 704x528, 320x240, 192x144",
        _grid(
            ("room", "open"),
            (1, 2, 3),
            300,
            ((704, 528),),
            tuple(
                SuiteInput(w, h, p) for p in ("vignette", "mild") for w, h in ((704, 528), *_LOW)
            ),
            speed=1.0,
            rotation=2.0,
        ),
    ),
    "resolution": Suite(
        "resolution",
        "clean 1280x960 renders of the ideal suite's paths (the resolution study's source)",
        _grid(("room", "corridor", "open"), (1, 2, 3), 300, ((1280, 960),)),
    ),
}
"""The built-in suites."""


def suite(name: str) -> Suite:
    """The suite ``name``.

    Raises:
        ValueError: Unknown name.
    """
    try:
        return SUITES[name]
    except KeyError:
        raise ValueError(f"unknown suite {name!r}: expected one of {', '.join(SUITES)}") from None


def build_suite(
    name: str,
    out: str | Path,
    *,
    frames: int | None = None,
    supersample: int = 1,
    overwrite: bool = False,
    sequences: Callable[[SuiteSequence], bool] | None = None,
    inputs: Callable[[SuiteInput], bool] | None = None,
    subset: str | None = None,
) -> dict[str, object]:
    """Renders and records suite ``name`` under ``out``; returns its manifest plus the total
    ``seconds`` it took.

    Args:
        name: Suite name.
        out: Output folder.
        frames: Overrides every sequence's frame count (recorded in the manifest).
        supersample: Render every sequence at this many times its size and average the
            blocks (:attr:`srvo.data.synth.SynthConfig.supersample`; recorded in the
            manifest). 1, the suites' definition, samples each pixel once, so fine and
            distant texture aliases; 2 integrates over the pixel as a sensor does, which
            removes the renderer's aliasing from what the odometry is judged on (see
            ``bench/results/vo_hard_supersampled.md``).
        overwrite: Replace an existing suite folder (one srvo wrote).
        sequences: Build only the sequences this returns true for (default: all).
        inputs: Record only the inputs this returns true for (default: all). An input keeps
            the degradation seed it has in the full suite, so a subset's folders are
            byte-identical to the full suite's.
        subset: How the subset was chosen, recorded in the manifest as ``"subset"``; required
            when ``sequences`` or ``inputs`` is given.

    The whole suite is built in a temporary sibling and moved into place when complete, so an
    interrupted run never leaves a manifest describing a mix of old and new recordings.

    Raises:
        ValueError: Unknown suite or bad frame count.
        OutputExistsError: ``out`` exists and ``overwrite`` is false.
        UnsafeOutputError: ``out`` is a file or a folder srvo did not write.
    """
    definition = suite(name)
    if frames is not None and frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    if not 1 <= supersample <= 8:
        raise ValueError(f"supersample must be in [1, 8], got {supersample}")
    if (sequences is not None or inputs is not None) and not subset:
        raise ValueError("a filtered suite needs a `subset` description for its manifest")
    chosen = tuple(s for s in definition.sequences if sequences is None or sequences(s))
    if not chosen:
        raise ValueError(f"the filter leaves none of the {name!r} suite's sequences")
    out = Path(out)
    with AtomicDir(out, kind="suite", overwrite=overwrite) as staging:
        manifest, seconds = _build_suite(
            definition, chosen, staging.staging, frames, supersample, inputs, subset
        )
    return {**manifest, "seconds": seconds}


def _build_suite(
    definition: Suite,
    chosen: tuple[SuiteSequence, ...],
    out: Path,
    frames: int | None,
    supersample: int,
    keep: Callable[[SuiteInput], bool] | None,
    subset: str | None,
) -> tuple[dict[str, object], float]:
    start = time.perf_counter()
    entries = []
    timings: dict[str, float] = {}
    for seq in chosen:
        n = frames or seq.frames
        root = out / seq.name
        t0 = time.perf_counter()
        synthesize(
            root / "render",
            SynthConfig(
                frames=n,
                width=seq.width,
                height=seq.height,
                scene=seq.scene,
                seed=seq.seed,
                speed_mps=seq.speed_mps,
                rotation_scale=seq.rotation_scale,
                supersample=supersample,
            ),
        )
        timings[f"{seq.name}/render"] = round(time.perf_counter() - t0, 3)
        inputs = []
        for k, rec in enumerate(seq.inputs):
            if keep is not None and not keep(rec):
                continue  # skipped, but k stays the full suite's: the same seed
            t1 = time.perf_counter()
            config = DegradeConfig(
                rec.width, rec.height, seed=1000 * seq.seed + k, camera=rec.preset
            )
            degrade_sequence(root / "render", root / rec.folder, config)
            inputs.append(
                {
                    **asdict(rec),
                    "path": f"{seq.name}/{rec.folder}",
                    "seed": config.seed,
                }
            )
            timings[f"{seq.name}/{rec.folder}"] = round(time.perf_counter() - t1, 3)
        entries.append(
            {
                **{k: v for k, v in asdict(seq).items() if k != "inputs"},
                "frames": n,
                "name": seq.name,
                "groundtruth": f"{seq.name}/render",
                "inputs": inputs,
            }
        )
    manifest: dict[str, object] = {
        "suite": definition.name,
        "version": definition.version,
        "description": definition.description,
        "frames_override": frames,
        "supersample": supersample,
        "sequences": entries,
    }
    if subset is not None:
        manifest["subset"] = subset
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    timings["total"] = round(time.perf_counter() - start, 3)
    (out / "timings.json").write_text(json.dumps(timings, indent=2) + "\n")
    return manifest, timings["total"]
