"""LR/HR pairs: the split by sequence, exact patch alignment, sharding, determinism."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from srvo.data.sequence import Sequence  # noqa: E402
from srvo.sr.baselines import bicubic_upsample  # noqa: E402
from srvo.sr.dataset import PatchConfig, PatchStream  # noqa: E402
from srvo.sr.pairs import (  # noqa: E402
    degrade_lr,
    downscale,
    find_sequences,
    iter_test_pairs,
    scale_of,
    split_sequences,
)


def test_split_holds_out_every_fifth_sequence() -> None:
    seqs = [Path(f"s{i:02d}") for i in range(1, 13)]
    train, test = split_sequences(seqs)
    assert test == [Path("s05"), Path("s10")]
    assert not set(train) & set(test)
    assert len(train) == 10
    assert split_sequences(seqs[:2]) == ([Path("s01")], [Path("s02")])


def test_scale_of_is_exact() -> None:
    assert scale_of((320, 240)) == scale_of((640, 480), (1408, 1056))
    assert str(scale_of((320, 240))) == "11/5"
    assert str(scale_of((192, 144))) == "11/3"
    with pytest.raises(ValueError, match="differently"):
        scale_of((320, 200))


def test_find_sequences(sr_data: Path, tmp_path: Path) -> None:
    assert [p.name for p in find_sequences(sr_data)] == ["seq_01", "seq_02", "seq_03"]
    assert find_sequences(sr_data / "seq_01") == [sr_data / "seq_01"]
    with pytest.raises(FileNotFoundError):
        find_sequences(tmp_path)
    with pytest.raises(FileNotFoundError):
        find_sequences(tmp_path / "missing")


def test_test_pairs_are_deterministic_and_noisy(sr_data: Path) -> None:
    a = list(iter_test_pairs([sr_data / "seq_02"], (320, 240), frames_per_sequence=2))
    b = list(iter_test_pairs([sr_data / "seq_02"], (320, 240), frames_per_sequence=2))
    assert [p.index for p in a] == [0, 2]
    np.testing.assert_array_equal(a[0].lr, b[0].lr)
    assert a[0].lr.shape == (240, 320) and a[0].hr.shape == (528, 704)
    impulses = int(((a[0].lr == 0) | (a[0].lr == 255)).sum())
    assert impulses >= round(0.004 * 320 * 240)


def _first(stream: PatchStream) -> tuple[np.ndarray, np.ndarray]:
    x, y = next(iter(stream))
    return x[0].numpy(), y[0].numpy()


def test_hr_patches_are_crops_of_the_whole_frame_bicubic(sr_data: Path) -> None:
    cfg = PatchConfig(lr_sizes=((320, 240),), noise=0.0, augment=False, patches_per_frame=2)
    x, y = _first(PatchStream([sr_data / "seq_01"], cfg, seed=1))
    assert x.shape == y.shape == (44, 44)
    seq = Sequence(sr_data / "seq_01")
    frames = [seq.frame(i) for i in range(len(seq))]
    seq.close()
    for hr in frames:
        match = _locate(hr.astype(np.float32) / 255, y)
        if match is not None:
            t, left = match
            up = bicubic_upsample(downscale(hr, (320, 240)), 704, 528)
            np.testing.assert_allclose(x, up[t : t + 44, left : left + 44], atol=1e-6)
            return
    pytest.fail("target patch not found in any frame")


def _locate(frame: np.ndarray, patch: np.ndarray) -> tuple[int, int] | None:
    import cv2

    res = cv2.matchTemplate(frame, patch, cv2.TM_SQDIFF)
    _, _, loc, _ = cv2.minMaxLoc(res)
    t, left = loc[1], loc[0]
    if np.array_equal(frame[t : t + patch.shape[0], left : left + patch.shape[1]], patch):
        return t, left
    return None


@pytest.mark.parametrize(("lr_size", "lr_patch"), [((320, 240), 20), ((192, 144), 12)])
def test_lr_patches_are_exactly_aligned(
    sr_data: Path, lr_size: tuple[int, int], lr_patch: int
) -> None:
    cfg = PatchConfig(
        input_kind="lr", lr_sizes=(lr_size,), noise=0.0, augment=False, patches_per_frame=3
    )
    x, y = _first(PatchStream([sr_data / "seq_02"], cfg, seed=2))
    assert x.shape == (lr_patch, lr_patch) and y.shape == (44, 44)
    seq = Sequence(sr_data / "seq_02")
    scale = scale_of(lr_size)
    for i in range(len(seq)):
        hr = seq.frame(i).astype(np.float32) / 255
        match = _locate(hr, y)
        if match is None:
            continue
        t, left = match
        assert t % scale.numerator == 0 and left % scale.numerator == 0
        lr = downscale(seq.frame(i), lr_size).astype(np.float32) / 255
        lt, ll = (
            t * scale.denominator // scale.numerator,
            left * scale.denominator // scale.numerator,
        )
        np.testing.assert_array_equal(x, lr[lt : lt + lr_patch, ll : ll + lr_patch])
        seq.close()
        return
    seq.close()
    pytest.fail("target patch not found")


def test_stream_length_sharding_and_determinism(sr_data: Path) -> None:
    cfg = PatchConfig(patches_per_frame=4, shuffle_buffer=8, noise_range=(0.002, 0.01))
    seqs = [sr_data / "seq_01"]
    full = PatchStream(seqs, cfg, seed=5)
    assert len(full) == 6 * 4 == len(list(full))
    ranks = [PatchStream(seqs, cfg, seed=5, rank=r, world_size=2) for r in (0, 1)]
    assert [len(r) for r in ranks] == [12, 12]
    firsts = [[x.numpy() for x, _ in r] for r in ranks]
    assert [len(f) for f in firsts] == [12, 12]
    odd = [PatchStream(seqs, cfg, seed=5, rank=r, world_size=4) for r in range(4)]
    assert [len(list(r)) for r in odd] == [4, 4, 4, 4]  # 6 frames: 4 ranks get 1 frame each
    a = [x.numpy() for x, _ in PatchStream(seqs, cfg, seed=5)]
    b = [x.numpy() for x, _ in PatchStream(seqs, cfg, seed=5)]
    assert all(np.array_equal(u, v) for u, v in zip(a, b, strict=True))
    full.set_epoch(1)
    c = [x.numpy() for x, _ in full]
    assert not all(np.array_equal(u, v) for u, v in zip(a, c, strict=True))


def test_degrade_lr_matches_the_data_layer(hr_frame: np.ndarray) -> None:
    lr = degrade_lr(hr_frame, (192, 144), noise=0.0)
    np.testing.assert_array_equal(lr, downscale(hr_frame, (192, 144)))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"input_kind": "lr"}, "one LR size"),
        ({"input_kind": "lr", "lr_sizes": ((320, 240),), "patch": 40}, "multiple of 11"),
        ({"input_kind": "x"}, "input_kind"),
        ({"noise_range": (0.1, 0.01)}, "noise"),
        ({"patch": 1000}, "does not fit"),
    ],
)
def test_bad_patch_config(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        PatchConfig(**kwargs).validate()  # type: ignore[arg-type]


def test_per_patch_degradations_are_aligned_and_deterministic(sr_data: Path) -> None:
    from srvo.sr.augment import AugmentConfig, package_photos

    plain = AugmentConfig(
        blur_prob=0,
        noise_prob=0,
        jpeg_prob=0,
        photometric_prob=0,
        impulse_max=0,
        kernels=("bicubic_aa",),
        orient=False,
    )
    cfg = PatchConfig(
        input_kind="lr",
        lr_sizes=((320, 240),),
        patch=44,
        patches_per_frame=2,
        degradations=plain,
        shuffle_buffer=4,
    )
    stream = PatchStream([sr_data / "seq_01"], cfg, seed=3)
    for x, y in list(stream)[:6]:
        assert x.shape == (1, 20, 20) and y.shape == (1, 44, 44)
        # with only the antialiased bicubic, the LR patch is the target's own reduction
        ref = downscale(np.rint(y[0].numpy() * 255).astype(np.uint8), (20, 20))
        assert float(np.abs(x[0].numpy() * 255 - ref).mean()) < 2.0  # crop margin, rounding
    full = PatchConfig(
        input_kind="lr",
        lr_sizes=((320, 240),),
        patch=44,
        patches_per_frame=2,
        degradations=AugmentConfig(),
        shuffle_buffer=4,
    )
    photos = dict(list(package_photos().items())[:2])
    a = PatchStream([sr_data / "seq_01"], full, seed=5, photos=photos, photo_repeat=1)
    b = PatchStream([sr_data / "seq_01"], full, seed=5, photos=photos, photo_repeat=1)
    assert a.frames == 6 + 2
    pa, pb = list(a), list(b)
    assert len(pa) == len(pb) == 16
    for (xa, ya), (xb, yb) in zip(pa, pb, strict=True):
        assert torch.equal(xa, xb) and torch.equal(ya, yb)
    a.set_epoch(1)
    assert not torch.equal(next(iter(a))[0], pa[0][0])  # a new epoch draws anew
    with pytest.raises(ValueError, match="per-patch degradations"):
        PatchStream([sr_data / "seq_01"], PatchConfig(), photos=photos)
