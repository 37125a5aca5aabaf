"""Benchmark suites: definitions, deterministic builds, manifests."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from srvo.data.sequence import Sequence
from srvo.data.suites import SUITES, build_suite, suite


def test_definitions_cover_what_the_experiments_need() -> None:
    for name in ("ideal", "paper", "hard"):
        seqs = suite(name).sequences
        assert len({s.scene for s in seqs}) >= 2
        assert len({s.seed for s in seqs}) >= 2
    assert {(s.width, s.height) for s in suite("ideal").sequences} == {(640, 480), (704, 528)}
    paper_inputs = {
        (i.width, i.height, i.preset) for s in suite("paper").sequences for i in s.inputs
    }
    assert paper_inputs == {(320, 240, "paper"), (192, 144, "paper")}
    hard = suite("hard").sequences
    assert all(s.speed_mps == 1.0 and s.rotation_scale > 1 for s in hard)
    assert {i.preset for s in hard for i in s.inputs} == {"vignette", "mild"}
    names = [s.name for s in SUITES["paper"].sequences]
    assert len(names) == len(set(names))
    with pytest.raises(ValueError, match="unknown suite"):
        suite("huge")


def test_resolution_suite_is_a_reduction_at_every_width_of_the_study() -> None:
    from srvo.experiments.resolution import DEFAULT_WIDTHS

    seqs = suite("resolution").sequences
    assert all(s.width >= max(DEFAULT_WIDTHS) and 4 * s.height == 3 * s.width for s in seqs)
    assert all(not s.inputs for s in seqs)  # the experiment reduces the clean render itself
    ideal = {(s.scene, s.seed, s.frames) for s in suite("ideal").sequences}
    assert {(s.scene, s.seed, s.frames) for s in seqs} == ideal  # the same paths


def test_tiny_suite_builds_deterministically(tmp_path: Path) -> None:
    manifest = build_suite("tiny", tmp_path / "a")
    build_suite("tiny", tmp_path / "b")
    assert (tmp_path / "a" / "manifest.json").read_bytes() == (
        tmp_path / "b" / "manifest.json"
    ).read_bytes()
    on_disk = json.loads((tmp_path / "a" / "manifest.json").read_text())
    assert on_disk["suite"] == "tiny" and on_disk["version"] == manifest["version"]
    for entry in on_disk["sequences"]:
        gt = Sequence(tmp_path / "a" / entry["groundtruth"])
        assert len(gt) == entry["frames"]
        for recorded in entry["inputs"]:
            seq = Sequence(tmp_path / "a" / recorded["path"])
            assert seq.frame(0).shape == (recorded["height"], recorded["width"])
            other = Sequence(tmp_path / "b" / recorded["path"])
            for i in range(len(seq)):
                assert (seq.frame(i) == other.frame(i)).all()
    assert json.loads((tmp_path / "a" / "timings.json").read_text())["total"] > 0
    with pytest.raises(FileExistsError):
        build_suite("tiny", tmp_path / "a")
    short = build_suite("tiny", tmp_path / "short", frames=3)
    assert short["frames_override"] == 3


def test_a_subset_keeps_each_inputs_seed_and_bytes(tmp_path: Path) -> None:
    full = build_suite("tiny", tmp_path / "full", frames=3)
    part = build_suite(
        "tiny", tmp_path / "part", frames=3, inputs=lambda i: i.preset == "mild", subset="mild"
    )
    assert part["subset"] == "mild" and "subset" not in full
    (entry,) = part["sequences"]  # type: ignore[attr-defined]
    (mild,) = entry["inputs"]
    assert mild["preset"] == "mild"
    # The second input of the full suite: its seed, so the same frames.
    assert mild["seed"] == full["sequences"][0]["inputs"][1]["seed"]  # type: ignore[index]
    a, b = Sequence(tmp_path / "full" / mild["path"]), Sequence(tmp_path / "part" / mild["path"])
    assert all((a.frame(i) == b.frame(i)).all() for i in range(3))
    assert not (tmp_path / "part" / entry["name"] / "88x66_paper").exists()
    with pytest.raises(ValueError, match="needs a `subset` description"):
        build_suite("tiny", tmp_path / "x", inputs=lambda i: True)
    with pytest.raises(ValueError, match="leaves none"):
        build_suite("tiny", tmp_path / "y", sequences=lambda s: False, subset="none")


def test_a_supersampled_suite_renders_each_pixel_as_an_area(tmp_path: Path) -> None:
    once = build_suite("tiny", tmp_path / "once", frames=2)
    twice = build_suite("tiny", tmp_path / "twice", frames=2, supersample=2)
    assert once["supersample"] == 1 and twice["supersample"] == 2
    entry = twice["sequences"][0]  # type: ignore[index]
    a = Sequence(tmp_path / "once" / entry["groundtruth"])
    b = Sequence(tmp_path / "twice" / entry["groundtruth"])
    assert a.frame(0).shape == b.frame(0).shape
    assert (a.groundtruth.positions == b.groundtruth.positions).all()  # same path
    # The same scene seen through area-integrated pixels: close to, not equal to, the point
    # samples (which use mip-mapped textures and alias where those are too fine).
    diff = abs(a.frame(0).astype(float) - b.frame(0).astype(float))
    assert 0 < diff.mean() < 12
    with pytest.raises(ValueError, match="supersample"):
        build_suite("tiny", tmp_path / "bad", supersample=0)
