"""times.txt and the image sources (folder, zip, colour, 16-bit, unreadable)."""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import cv2
import numpy as np
import pytest

from srvo.data.images import ImageSource
from srvo.data.times import FrameTimes, read_times, write_times
from srvo.errors import SequenceFormatError


def test_times_round_trip_is_exact(tmp_path: Path, rng: np.random.Generator) -> None:
    stamps = np.cumsum(rng.uniform(0.01, 0.05, 20)) + 1.4e9
    times = FrameTimes(np.arange(20), stamps, rng.uniform(1, 30, 20))
    write_times(tmp_path / "times.txt", times)
    back = read_times(tmp_path / "times.txt")
    assert np.array_equal(back.timestamps_secs, stamps)
    assert back.exposures_ms is not None and times.exposures_ms is not None
    assert np.array_equal(back.exposures_ms, times.exposures_ms)
    no_exposure = FrameTimes(np.arange(3), np.array([0.0, 0.1, 0.2]), None)
    write_times(tmp_path / "t2.txt", no_exposure)
    assert read_times(tmp_path / "t2.txt").exposures_ms is None


@pytest.mark.parametrize(
    ("text", "line", "fragment"),
    [
        ("0 0.0 10\n1 0.1 10\n2 0.1 10\n", 3, "timestamps must increase: 0.1 after 0.1"),
        ("0 0.0 10\n1 0.2 10\n2 0.1 10\n", 3, "timestamps must increase"),
        ("0 0.0 10\n1 abc 10\n", 2, "expected 'id timestamp [exposure_ms]' numbers"),
        ("0 0.0 10 4 5\n", 1, "got 5 values"),
        ("0 0.0 10\n1 0.1\n", 2, "some lines have an exposure"),
        ("0 0.0 -1\n", 1, "exposure must be positive"),
        ("0 nan 10\n", 1, "non-finite timestamp"),
    ],
)
def test_bad_times_name_the_line(tmp_path: Path, text: str, line: int, fragment: str) -> None:
    path = tmp_path / "times.txt"
    path.write_text(text)
    with pytest.raises(SequenceFormatError, match=re.escape(fragment)) as info:
        read_times(path)
    assert info.value.line == line


def _png(image: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", image)
    assert ok
    return bytes(data)


def test_folder_and_zip_sources_agree_and_sort_by_name(
    tmp_path: Path, rng: np.random.Generator
) -> None:
    frames = [rng.integers(0, 256, (12, 16), dtype=np.uint8) for _ in range(3)]
    (tmp_path / "a" / "images").mkdir(parents=True)
    (tmp_path / "b").mkdir()
    with zipfile.ZipFile(tmp_path / "b" / "images.zip", "w") as archive:
        for i in (2, 0, 1):  # written out of order on purpose
            (tmp_path / "a" / "images" / f"{i:05d}.png").write_bytes(_png(frames[i]))
            archive.writestr(f"{i:05d}.png", _png(frames[i]))
    for root in (tmp_path / "a", tmp_path / "b"):
        source = ImageSource(root)
        assert len(source) == 3
        for i in range(3):
            assert np.array_equal(source.read(i), frames[i])
        source.close()


def test_colour_and_16_bit_become_8_bit_grey(tmp_path: Path) -> None:
    (tmp_path / "images").mkdir()
    colour = np.zeros((4, 4, 3), np.uint8)
    colour[..., 2] = 200  # red in BGR
    cv2.imwrite(str(tmp_path / "images" / "0.png"), colour)
    cv2.imwrite(str(tmp_path / "images" / "1.png"), np.full((4, 4), 257 * 100, np.uint16))
    source = ImageSource(tmp_path)
    assert source.read(0).dtype == np.uint8
    assert int(source.read(0)[0, 0]) == round(0.299 * 200)
    assert int(source.read(1)[0, 0]) == 100


def test_unreadable_and_missing_images(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"no images/ folder or images\.zip"):
        ImageSource(tmp_path)
    (tmp_path / "images").mkdir()
    with pytest.raises(FileNotFoundError, match=r"no \.png/\.jpg frames"):
        ImageSource(tmp_path)
    (tmp_path / "images" / "00000.png").write_bytes(b"not a png")
    with pytest.raises(SequenceFormatError, match=r"00000\.png: unreadable image"):
        ImageSource(tmp_path).read(0)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "images.zip").write_bytes(b"garbage")
    with pytest.raises(SequenceFormatError, match="not a valid zip"):
        ImageSource(tmp_path / "other")
