"""The networks: structure, cost, output sizes, the in-graph switching median."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from srvo.sr.baselines import switching_median as np_switching_median  # noqa: E402
from srvo.sr.models import (  # noqa: E402
    MODEL_NAMES,
    LRNet,
    PaperNet,
    build_model,
    macs_per_output_pixel,
    median3x3,
    switching_median,
)

pytestmark = pytest.mark.usefixtures("torch_threads")


def test_paper_net_is_eq_5_6() -> None:
    net = PaperNet()
    convs = [m for m in net.modules() if isinstance(m, torch.nn.Conv2d)]
    assert len(convs) == 9
    assert all(c.kernel_size == (3, 3) for c in convs)
    assert (convs[0].in_channels, convs[0].out_channels) == (1, 64)
    assert (convs[-1].in_channels, convs[-1].out_channels) == (64, 1)
    assert macs_per_output_pixel(net) == 259_200
    assert sum(p.numel() for p in net.parameters()) == 259_713


def test_paper_residual_block_scales_the_identity() -> None:
    net = PaperNet(c=0.25)
    block = net.body.blocks[0]
    for conv in (block.conv1, block.conv2):
        torch.nn.init.zeros_(conv.weight)
        torch.nn.init.zeros_(conv.bias)
    x = torch.randn(1, 64, 5, 5)
    torch.testing.assert_close(block(x), 0.25 * x)


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_hr_models_keep_size_and_lr_models_scale_exactly(name: str) -> None:
    for lr_size in ((320, 240), (192, 144)):
        if name in ("lr", "block"):
            scale = "11/5" if lr_size == (320, 240) else "11/3"
            model = build_model(name, scale=scale, features=8, layers=1)
            x = torch.rand(1, 1, lr_size[1], lr_size[0])
        else:
            model = build_model(name)
            x = torch.rand(1, 1, 528 // 4, 704 // 4)  # any (even) size
        with torch.no_grad():
            y = model(x)
        expected = (528, 704) if name in ("lr", "block") else tuple(x.shape[-2:])
        assert tuple(y.shape[-2:]) == expected


def test_fast_models_are_cheaper() -> None:
    paper = macs_per_output_pixel(PaperNet())
    unshuffle = macs_per_output_pixel(build_model("paper_unshuffle"))
    assert unshuffle == pytest.approx(paper / 4, rel=0.02)
    fast = macs_per_output_pixel(LRNet("11/5", features=48, layers=8), (320, 240))
    assert fast < paper / 5


def test_lr_net_starts_as_switching_median_plus_bicubic(rng: np.random.Generator) -> None:
    lr = rng.integers(1, 255, (25, 40)).astype(np.uint8)  # sides: multiples of 5
    lr[5, 7], lr[10, 20] = 0, 255
    x = torch.from_numpy(lr.astype(np.float32) / 255)[None, None]
    with torch.no_grad():
        y = LRNet("11/5")(x)[0, 0].numpy()
    clean = np_switching_median(lr).astype(np.float32) / 255
    ref = cv2.resize(clean, (88, 55), interpolation=cv2.INTER_CUBIC)
    np.testing.assert_allclose(y, ref, atol=1e-5)


def test_median3x3_is_cv2_median(rng: np.random.Generator) -> None:
    img = rng.integers(0, 256, (17, 23)).astype(np.uint8)
    x = torch.from_numpy(img.astype(np.float32))[None, None]
    np.testing.assert_array_equal(median3x3(x)[0, 0].numpy(), cv2.medianBlur(img, 3))
    noisy = img.copy()
    noisy[3, 4], noisy[0, 0] = 0, 255
    clean, mask = switching_median(torch.from_numpy(noisy.astype(np.float32) / 255)[None, None])
    np.testing.assert_allclose(clean[0, 0].numpy() * 255, np_switching_median(noisy), atol=1e-4)
    assert mask.sum().item() == int(((noisy == 0) | (noisy == 255)).sum())


def test_unknown_model() -> None:
    with pytest.raises(ValueError, match="unknown model"):
        build_model("edsr")


@pytest.mark.parametrize(
    ("p", "q", "h", "w"), [(11, 5, 240, 320), (11, 3, 144, 192), (11, 10, 40, 60), (11, 12, 36, 48)]
)
def test_rational_bicubic_is_torch_bicubic(p: int, q: int, h: int, w: int) -> None:
    from srvo.sr.models import RationalBicubic

    x = torch.rand(2, 1, h, w, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    ours = RationalBicubic(p, q).double()(x)
    ref = torch.nn.functional.interpolate(
        x, size=(h * p // q, w * p // q), mode="bicubic", align_corners=False
    )
    assert ours.shape == ref.shape
    torch.testing.assert_close(ours, ref, atol=1e-7, rtol=0)


@pytest.mark.parametrize(("scale", "lr_hw"), [("11/5", (240, 320)), ("11/3", (144, 192))])
def test_block_net_starts_as_exact_bicubic(scale: str, lr_hw: tuple[int, int]) -> None:
    from srvo.sr.models import BlockNet

    net = BlockNet(scale=scale, features=8, layers=1, slope=0.1).eval()
    x = torch.rand(1, 1, *lr_hw) * 0.9 + 0.05  # no 0/1 pixels: the median changes nothing
    with torch.no_grad():
        y = net(x)
    assert y.shape[-2:] == (528, 704) == net.output_size(*lr_hw)
    ref = torch.nn.functional.interpolate(x, size=(528, 704), mode="bicubic", align_corners=False)
    assert float((y - ref).abs().max()) < 1e-4  # the skip is the exact bicubic, borders included
    with torch.no_grad():  # a learned residual changes the output
        net.up.bias.fill_(0.01)
        assert float((net(x) - ref).abs().mean()) > 0.005
    assert macs_per_output_pixel(net, (lr_hw[1], lr_hw[0])) < 1_000  # ≪ the paper's 259,200


def test_block_net_removes_impulses_through_the_skip() -> None:
    from srvo.sr.models import BlockNet

    net = BlockNet(scale="11/5", features=8, layers=1).eval()
    x = torch.full((1, 1, 40, 40), 0.5)
    x[0, 0, 10, 10], x[0, 0, 20, 30] = 0.0, 1.0
    with torch.no_grad():
        y = net(x)
    assert float((y - 0.5).abs().max()) < 1e-5  # the switching median cleaned both impulses


@pytest.mark.parametrize("scale", ["11/5", "11/3"])
def test_block_net_rep_branches_fold_to_one_conv(scale: str) -> None:
    from srvo.sr.models import BlockNet, RepConv3

    torch.manual_seed(0)
    net = BlockNet(scale=scale, features=8, layers=2, slope=0.1, rep=True).eval()
    for module in net.modules():  # random weights everywhere, the output conv included
        if isinstance(module, torch.nn.Conv2d) and module is not net.head:
            torch.nn.init.normal_(module.weight, std=0.1)
            assert module.bias is not None
            torch.nn.init.normal_(module.bias, std=0.1)
    fused = net.fused()
    assert sum(isinstance(m, RepConv3) for m in net.modules()) == 2
    assert not any(isinstance(m, RepConv3) for m in fused.modules())
    den = int(scale.split("/")[1])
    x = torch.rand(1, 1, 8 * den, 10 * den)
    with torch.no_grad():
        torch.testing.assert_close(fused(x), net(x), atol=1e-5, rtol=1e-5)
        branches = net.body[0]
        assert isinstance(branches, RepConv3)
        feat = torch.rand(1, 8, 6, 7)
        torch.testing.assert_close(branches.fold()(feat), branches(feat), atol=1e-5, rtol=1e-5)


def test_block_net_front_end_starts_as_the_plain_net_and_exports(tmp_path: Path) -> None:
    from srvo.sr.export import export_onnx
    from srvo.sr.models import BlockNet

    torch.manual_seed(0)
    plain = BlockNet(scale="11/3", features=8, layers=1, slope=0.1).eval()
    torch.nn.init.normal_(plain.up.weight, std=0.05)
    front = BlockNet(scale="11/3", features=8, layers=1, slope=0.1, front=4, front_layers=2)
    missing, unexpected = front.load_state_dict(plain.state_dict(), strict=False)
    assert not unexpected and {k.split(".")[0] for k in missing} == {"front", "front_head"}
    front.eval()
    x = torch.rand(1, 1, 36, 48)
    with torch.no_grad():
        torch.testing.assert_close(front(x), plain(x))  # the front's 1x1 conv starts at zero
        assert front.front_head is not None
        torch.nn.init.normal_(front.front_head.weight, std=0.05)
        assert not torch.allclose(front(x), plain(x))  # and it is wired in
    assert front.kwargs["front"] == 4 and "front" not in plain.kwargs
    report = export_onnx(front, tmp_path / "front.onnx")
    assert report.max_abs_diff < 1e-4
