"""Super-resolution networks (PyTorch; imported only by training and export).

Every model maps a ``(N, 1, h, w)`` float32 tensor with values in ``[0, 1]`` to a
``(N, 1, H, W)`` tensor on the same scale. Two input kinds:

- ``input_kind = "hr"``: the input is the noisy low-resolution frame already upsampled to the
  output size with OpenCV ``INTER_CUBIC`` (== ``F.interpolate(mode="bicubic",
  align_corners=False)``; :func:`srvo.sr.baselines.bicubic_upsample` is the one implementation
  used in training and inference). These models keep the spatial size. The paper's networks
  (``srcnn``, ``vdsr``, ``paper``) and ``paper_unshuffle`` are of this kind; they serve any scale,
  2.2 and 11/3 included, with one set of weights.
- ``input_kind = "lr"``: the input is the noisy low-resolution frame itself; the model carries a
  fixed rational scale ``num/den`` (``11/5`` for 320×240 → 704×528, ``11/3`` for 192×144 →
  704×528) and returns ``(h·num // den, w·num // den)``. The bicubic skip is inside the graph.

MAC counts per output pixel (:func:`macs_per_output_pixel`) are analytic; for the paper's
network they give the 259,200 of ``sr.md``.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from fractions import Fraction
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = [
    "MODEL_NAMES",
    "SRCNN",
    "VDSR",
    "BlockNet",
    "LRNet",
    "PaperNet",
    "PaperUnshuffle",
    "RationalBicubic",
    "RepConv3",
    "SRModel",
    "build_model",
    "macs_per_output_pixel",
    "median3x3",
    "switching_median",
]


class SRModel(nn.Module):
    """Base class: records how the model is fed and how it was built.

    Attributes:
        arch: Registry name (see :data:`MODEL_NAMES`).
        input_kind: ``"hr"`` (bicubic-upsampled input at the output size) or ``"lr"``.
        scale: Output/input size ratio for ``"lr"`` models, ``None`` for ``"hr"`` models.
        kwargs: The constructor arguments, to rebuild the model from a checkpoint.
    """

    arch: str = ""
    input_kind: str = "hr"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__()
        self.kwargs: dict[str, Any] = dict(kwargs)
        self.scale: Fraction | None = None


def _conv(cin: int, cout: int, k: int = 3, *, bias: bool = True) -> nn.Conv2d:
    return nn.Conv2d(cin, cout, k, padding=k // 2, bias=bias)


class SRCNN(SRModel):
    """SRCNN, the 9-5-5 variant of Dong et al. 2016 (64 and 32 filters, ~57k parameters).

    Zero ("same") padding, so the output keeps the input size (as yjn870/SRCNN-pytorch), and no
    input skip. Input: the bicubic-upsampled frame.
    """

    arch = "srcnn"

    def __init__(self, f1: int = 64, f2: int = 32) -> None:
        super().__init__(f1=f1, f2=f2)
        self.body = nn.Sequential(
            _conv(1, f1, 9), nn.ReLU(inplace=True), _conv(f1, f2, 5), nn.ReLU(inplace=True)
        )
        self.tail = _conv(f2, 1, 5)

    def forward(self, x: Tensor) -> Tensor:
        """Restores a bicubic-upsampled frame."""
        out: Tensor = self.tail(self.body(x))
        return out


class VDSR(SRModel):
    """VDSR (Kim et al. 2016): 20 3×3 convolutions, 64 filters, ReLU, global residual.

    As twtygqyy/pytorch-vdsr, the convolutions have no bias.
    """

    arch = "vdsr"

    def __init__(self, depth: int = 20, features: int = 64) -> None:
        super().__init__(depth=depth, features=features)
        layers: list[nn.Module] = [_conv(1, features, bias=False), nn.ReLU(inplace=True)]
        for _ in range(depth - 2):
            layers += [_conv(features, features, bias=False), nn.ReLU(inplace=True)]
        layers.append(_conv(features, 1, bias=False))
        self.body = nn.Sequential(*layers)
        for m in self.modules():  # He initialisation, as the paper
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
        last = layers[-1]
        assert isinstance(last, nn.Conv2d)
        nn.init.zeros_(last.weight)  # start at the identity (bicubic)

    def forward(self, x: Tensor) -> Tensor:
        """Adds the predicted residual to the bicubic-upsampled frame."""
        out: Tensor = x + self.body(x)
        return out


class _PaperRes(nn.Module):
    """Eq. 5: ``Res(x) = c·(W σ(W x) + x)`` (two distinct 3×3 convolutions)."""

    def __init__(self, features: int, c: float) -> None:
        super().__init__()
        self.conv1 = _conv(features, features)
        self.conv2 = _conv(features, features)
        self.c = c

    def forward(self, x: Tensor) -> Tensor:
        out: Tensor = self.c * (self.conv2(F.relu(self.conv1(x))) + x)
        return out


class _PaperBody(nn.Module):
    """Eq. 6 with ``cin`` input and ``cout`` output channels: W2(W1 Res³(W1 x) + W1 x)."""

    def __init__(self, cin: int, cout: int, features: int, blocks: int, c: float) -> None:
        super().__init__()
        self.head = _conv(cin, features)
        self.blocks = nn.Sequential(*(_PaperRes(features, c) for _ in range(blocks)))
        self.fuse = _conv(features, features)
        self.tail = _conv(features, cout)

    def forward(self, x: Tensor) -> Tensor:
        first = self.head(x)
        out: Tensor = self.tail(self.fuse(self.blocks(first)) + first)
        return out


class PaperNet(SRModel):
    """The reference paper's network, exactly Eq. 5–6.

    ``y = W2(W1 Res³(W1 x) + W1 x)``: a 1→64 convolution, three residual blocks
    ``c·(W σ(W x) + x)``, a 64→64 convolution, the global skip from the first convolution and a
    64→1 convolution; all 3×3. Nine convolutions, 259,200 MACs per output pixel. There is no skip
    from the input image (the paper's point: noise must not pass straight through).

    Args:
        c: The residual scaling constant. The paper does not give its value; 0.5 is ours.
        features: Filters per convolution (64 in the paper).
        blocks: Residual blocks (3 in the paper).
    """

    arch = "paper"

    def __init__(self, c: float = 0.5, features: int = 64, blocks: int = 3) -> None:
        super().__init__(c=c, features=features, blocks=blocks)
        self.body = _PaperBody(1, 1, features, blocks, c)

    def forward(self, x: Tensor) -> Tensor:
        """Restores a bicubic-upsampled frame."""
        out: Tensor = self.body(x)
        return out


class PaperUnshuffle(SRModel):
    """Fast model (a): the paper's body on a pixel-unshuffled ×2 input, pixel-shuffled back.

    The input is the bicubic-upsampled frame at the output size (both sizes even), which is
    rearranged to ``4 × H/2 × W/2``; the body runs at a quarter of the pixels and returns 4
    channels that pixel-shuffle to the output (Real-ESRGAN's x2 trick). About 4× fewer MACs than
    :class:`PaperNet` with the same depth. One model serves every scale.

    Args:
        c: Residual scaling constant.
        features: Filters per convolution.
        blocks: Residual blocks.
        residual: Add the input (bicubic) to the output.
    """

    arch = "paper_unshuffle"

    def __init__(
        self, c: float = 0.5, features: int = 64, blocks: int = 3, residual: bool = True
    ) -> None:
        super().__init__(c=c, features=features, blocks=blocks, residual=residual)
        self.body = _PaperBody(4, 4, features, blocks, c)
        self.residual = residual

    def forward(self, x: Tensor) -> Tensor:
        """Restores a bicubic-upsampled frame with even height and width."""
        out = F.pixel_shuffle(self.body(F.pixel_unshuffle(x, 2)), 2)
        return x + out if self.residual else out


_MEDIAN9 = (  # Devillard's 19-exchange median-of-9 network (indices into the 3×3 window)
    (1, 2), (4, 5), (7, 8), (0, 1), (3, 4), (6, 7), (1, 2), (4, 5), (7, 8), (0, 3),
    (5, 8), (4, 7), (3, 6), (1, 4), (2, 5), (4, 7), (4, 2), (6, 4), (4, 2),
)  # fmt: skip


def median3x3(x: Tensor) -> Tensor:
    """3×3 median with replicated borders (as ``cv2.medianBlur(img, 3)``), ONNX-exportable.

    A sorting network of ``minimum``/``maximum`` on the nine shifted copies.
    """
    h, w = x.shape[-2], x.shape[-1]
    padded = F.pad(x, (1, 1, 1, 1), mode="replicate")
    p = [padded[..., dy : dy + h, dx : dx + w] for dy in range(3) for dx in range(3)]
    for a, b in _MEDIAN9:
        p[a], p[b] = torch.minimum(p[a], p[b]), torch.maximum(p[a], p[b])
    return p[4]


def switching_median(x: Tensor) -> tuple[Tensor, Tensor]:
    """Replaces pixels at exactly 0 or 1 (8-bit 0/255 impulses) by their 3×3 median.

    Returns:
        The cleaned image and the impulse mask (float, 1 at replaced pixels).
    """
    mask = ((x <= 0.0) | (x >= 1.0)).to(x.dtype)
    return torch.where(mask > 0, median3x3(x), x), mask


def _keys_cubic(x: float, a: float = -0.75) -> float:
    x = abs(x)
    if x <= 1:
        return ((a + 2) * x - (a + 3)) * x * x + 1
    if x < 2:
        return ((a * x - 5 * a) * x + 8 * a) * x - 4 * a
    return 0.0


class RationalBicubic(nn.Module):
    """Bicubic resize by an exact rational factor ``p/q`` as two strided convolutions.

    Equal (to float rounding) to ``F.interpolate(mode="bicubic", align_corners=False)`` with
    output size ``n·p/q`` — Keys' cubic with a = −0.75, half-pixel centres, clamped borders —
    for inputs whose sides are multiples of ``q``. Along each axis, every block of ``q`` input
    pixels gives ``p`` output pixels; the ``p`` phases are fixed 4-tap filters, so the resize is
    a ``(1 → p)``-channel convolution with stride ``q`` followed by an interleave. This exports
    to plain ``Conv``/``Transpose``/``Reshape`` (onnxruntime's ``Resize`` is several times
    slower at 704×528).

    Args:
        p: Output pixels per block.
        q: Input pixels per block.
    """

    def __init__(self, p: int, q: int) -> None:
        super().__init__()
        taps: list[dict[int, float]] = []
        for j in range(p):
            centre = (j + 0.5) * q / p - 0.5
            base = math.floor(centre)
            taps.append({base + t: _keys_cubic(centre - (base + t)) for t in range(-1, 3)})
        self.lo = min(min(t) for t in taps)
        hi = max(max(t) for t in taps)
        self.pad_lo, self.pad_hi = max(0, -self.lo), max(0, hi - (q - 1))
        size = hi - self.lo + 1
        weight = torch.zeros(p, 1, 1, size, dtype=torch.float64)
        for j, tap in enumerate(taps):
            for offset, value in tap.items():
                weight[j, 0, 0, offset - self.lo] = value
        self.weight: Tensor
        self.register_buffer("weight", weight.float())
        self.p, self.q = p, q

    def _axis(self, x: Tensor) -> Tensor:
        """Resizes the last axis of ``(N, 1, h, w)``."""
        n, h = x.shape[0], x.shape[2]
        x = F.pad(x, (self.pad_lo, self.pad_hi, 0, 0), mode="replicate")
        start = self.lo + self.pad_lo  # >= 0
        if start:
            x = x[..., start:]
        y = F.conv2d(x, self.weight, stride=(1, self.q))  # (N, p, h, w/q)
        return y.permute(0, 2, 3, 1).reshape(n, 1, h, -1)

    def forward(self, x: Tensor) -> Tensor:
        """Resizes ``(N, 1, h, w)`` (sides multiples of ``q``) to ``(N, 1, h·p/q, w·p/q)``."""
        y = self._axis(x)
        return self._axis(y.transpose(2, 3)).transpose(2, 3)


class LRNet(SRModel):
    """Fast model (b): all convolutions at the low resolution, sub-pixel upsampling at the end.

    ``x_clean, mask = switching_median(x)`` (optional, in the graph); a plain stack of 3×3
    convolutions with ReLU on ``[x_clean, mask]`` with a local skip; a convolution to ``r²``
    channels and PixelShuffle ×r; a bilinear resize of that residual to the exact output size
    ``(h·num / den, w·num / den)``; plus the bicubic upsampling of ``x_clean`` (the global
    skip). Both resizes are :class:`RationalBicubic` (bicubic, a = −0.75, exactly as
    ``F.interpolate``), so the input sides must be multiples of ``den`` (320×240 and 192×144
    are).

    Args:
        scale: Output/input size ratio as ``"num/den"`` (``"11/5"`` or ``"11/3"``) or a number.
        features: Filters per convolution.
        layers: 3×3 convolutions between the head and the upsampling convolution.
        shuffle: PixelShuffle factor ``r`` (default: ``round(scale)``).
        denoise: Put the switching median in front.
    """

    arch = "lr"
    input_kind = "lr"

    def __init__(
        self,
        scale: str | float = "11/5",
        features: int = 48,
        layers: int = 6,
        shuffle: int | None = None,
        denoise: bool = True,
    ) -> None:
        frac = Fraction(str(scale)).limit_denominator(64)
        r = shuffle if shuffle is not None else max(1, round(frac))
        super().__init__(
            scale=f"{frac.numerator}/{frac.denominator}",
            features=features,
            layers=layers,
            shuffle=r,
            denoise=denoise,
        )
        self.scale = frac
        self.num, self.den, self.r, self.denoise = frac.numerator, frac.denominator, r, denoise
        self.head = _conv(2 if denoise else 1, features)
        body: list[nn.Module] = []
        for _ in range(layers):
            body += [_conv(features, features), nn.ReLU(inplace=True)]
        self.body = nn.Sequential(*body)
        self.up = _conv(features, r * r)
        self.skip_resize = RationalBicubic(frac.numerator, frac.denominator)
        res = frac / r
        self.res_resize = RationalBicubic(res.numerator, res.denominator)
        nn.init.zeros_(self.up.weight)
        if self.up.bias is not None:
            nn.init.zeros_(self.up.bias)

    def output_size(self, h: int, w: int) -> tuple[int, int]:
        """The output ``(H, W)`` for an ``h × w`` input."""
        return h * self.num // self.den, w * self.num // self.den

    def forward(self, x: Tensor) -> Tensor:
        """Super-resolves a low-resolution frame (sides multiples of ``den``) by ``num/den``."""
        if self.denoise:
            clean, mask = switching_median(x)
            feat = self.head(torch.cat([clean, mask], dim=1))
        else:
            clean = x
            feat = self.head(x)
        feat = F.relu(feat)
        res = F.pixel_shuffle(self.up(self.body(feat) + feat), self.r)
        out: Tensor = self.skip_resize(clean) + self.res_resize(res)
        return out


def _block_bicubic_weight(num: int, den: int) -> Tensor:
    """The exact ``num/den`` bicubic (a = −0.75, clamped borders) as a 3×3 conv on the block grid.

    Input: the frame padded by one block (replicate) and pixel-unshuffled by ``den``
    (``den²`` channels, one per pixel of a block); output: ``num²`` channels, one per output
    pixel of the block, which pixel-shuffle by ``num`` to the resized frame.
    """
    taps = torch.zeros(num, 3, den, dtype=torch.float64)  # [output phase, block tap, pixel]
    for j in range(num):
        centre = (j + 0.5) * den / num - 0.5
        base = math.floor(centre)
        for t in range(-1, 3):
            offset = base + t  # LR pixel relative to the block start, in [-2, den + 1]
            taps[j, offset // den + 1, offset % den] += _keys_cubic(centre - offset)
    weight = torch.einsum("akc,bld->abcdkl", taps, taps)  # (jy, jx, iy, ix, ky, kx)
    return weight.reshape(num * num, den * den, 3, 3).float()


class RepConv3(nn.Module):
    """A 3×3 convolution trained with 1×1 and identity branches, folded for export (RepVGG).

    ``y = conv3(x) + conv1(x) + x`` while training; :meth:`fold` returns the single 3×3
    convolution that computes the same (exactly, up to float rounding): the 1×1 kernel and the
    identity are added to the centre tap. No normalisation, so the fold needs no statistics.

    Args:
        features: Input and output channels.
    """

    def __init__(self, features: int) -> None:
        super().__init__()
        self.conv3 = _conv(features, features)
        self.conv1 = nn.Conv2d(features, features, 1)
        self.features = features

    def forward(self, x: Tensor) -> Tensor:
        """The three branches, summed."""
        out: Tensor = self.conv3(x) + self.conv1(x) + x
        return out

    def fold(self) -> nn.Conv2d:
        """The equivalent plain 3×3 convolution."""
        conv = _conv(self.features, self.features)
        with torch.no_grad():
            weight = self.conv3.weight.detach().clone()
            weight[:, :, 1, 1] += self.conv1.weight.detach()[:, :, 0, 0]
            weight[:, :, 1, 1] += torch.eye(self.features, dtype=weight.dtype)
            conv.weight.copy_(weight)
            assert self.conv3.bias is not None and self.conv1.bias is not None
            assert conv.bias is not None
            conv.bias.copy_(self.conv3.bias.detach() + self.conv1.bias.detach())
        return conv


class BlockNet(SRModel):
    """Real-time model ``rt``: the whole network on the ``den × den`` block grid, no resize.

    An exact ``num/den`` scale maps every ``den × den`` block of input pixels to a
    ``num × num`` block of output pixels, so the frame is pixel-unshuffled by ``den`` (320×240
    at 11/5 and 192×144 at 11/3 both become a 64×48 grid), a small residual stack of 3×3
    convolutions runs on that grid (the LR body at the lowest resolution: 1/25 or 1/9 of the
    LR pixels, with wide, efficient convolutions), a convolution predicts the ``num²`` output
    pixels of each block and a pixel shuffle by ``num`` lays them out. The global skip is the
    exact bicubic upsampling of the switching-median-cleaned frame, itself a fixed 3×3
    convolution on the same grid (:func:`_block_bicubic_weight`), so the graph is only
    median, pad, SpaceToDepth, Conv and DepthToSpace.

    Args:
        scale: ``"num/den"`` (``"11/5"`` or ``"11/3"``).
        features: Filters per convolution.
        layers: 3×3 convolutions between the head and the output convolution.
        denoise: Put the switching median in front (and feed its mask).
        slope: Negative slope of the activations (0: ReLU; a leaky one cannot die).
        rep: Train the body convolutions as :class:`RepConv3` (3×3 + 1×1 + identity);
            :meth:`fused` folds them, so the exported graph is the same as without.
        front: Channels of a pixel-level front end (0: none): ``front_layers`` 3×3
            convolutions with leaky activations at the input resolution on [clean, mask],
            pixel-unshuffled like the planes and added to the head through a 1×1 convolution
            (zero at start, so a model without it is a valid initialisation), so the grid sees
            per-pixel nonlinear features, not only the raw block.
        front_layers: Convolutions in the front end.
    """

    arch = "block"
    input_kind = "lr"

    def __init__(
        self,
        scale: str | float = "11/5",
        features: int = 48,
        layers: int = 3,
        denoise: bool = True,
        slope: float = 0.0,
        rep: bool = False,
        front: int = 0,
        front_layers: int = 1,
    ) -> None:
        frac = Fraction(str(scale)).limit_denominator(64)
        kwargs: dict[str, Any] = {"denoise": denoise, "slope": slope, "rep": rep}
        if front:
            kwargs.update(front=front, front_layers=front_layers)
        super().__init__(
            scale=f"{frac.numerator}/{frac.denominator}",
            features=features,
            layers=layers,
            **kwargs,
        )
        self.rep = rep
        self.slope = slope
        self.scale = frac
        self.num, self.den, self.denoise = frac.numerator, frac.denominator, denoise
        cin = self.den * self.den * (2 if denoise else 1)
        self.head = nn.Conv2d(cin, features, 3)  # valid: the padding block is consumed here
        self.front: nn.Sequential | None = None
        self.front_head: nn.Conv2d | None = None
        if front:
            stages: list[nn.Module] = []
            for k in range(front_layers):
                stages.append(_conv(2 if denoise else 1, front) if k == 0 else _conv(front, front))
                stages.append(nn.LeakyReLU(slope, inplace=True))
            self.front = nn.Sequential(*stages)
            self.front_head = nn.Conv2d(self.den * self.den * front, features, 1)
            nn.init.zeros_(self.front_head.weight)
            if self.front_head.bias is not None:
                nn.init.zeros_(self.front_head.bias)
        body: list[nn.Module] = []
        for _ in range(layers):
            conv = RepConv3(features) if rep else _conv(features, features)
            body += [conv, nn.LeakyReLU(slope, inplace=True)]
        self.body = nn.Sequential(*body)
        self.up = _conv(features, self.num * self.num)
        self.skip_weight: Tensor
        self.register_buffer("skip_weight", _block_bicubic_weight(self.num, self.den))
        nn.init.zeros_(self.up.weight)
        if self.up.bias is not None:
            nn.init.zeros_(self.up.bias)

    def output_size(self, h: int, w: int) -> tuple[int, int]:
        """The output ``(H, W)`` for an ``h × w`` input."""
        return h * self.num // self.den, w * self.num // self.den

    def fused(self) -> BlockNet:
        """An equal model (eval mode) with every :class:`RepConv3` folded to one convolution.

        Its ``kwargs`` still say ``rep=True`` (how it was trained); the graph is a plain one.
        """
        out = copy.deepcopy(self).eval()
        for i, module in enumerate(out.body):
            if isinstance(module, RepConv3):
                out.body[i] = module.fold()
        return out

    def forward(self, x: Tensor) -> Tensor:
        """Super-resolves a low-resolution frame (sides multiples of ``den``) by ``num/den``."""
        d = self.den
        if self.denoise:
            clean, mask = switching_median(x)
            planes = torch.cat([clean, mask], dim=1)
        else:
            clean = planes = x
        padded = F.pad(planes, (d, d, d, d), mode="replicate")
        blocks = F.pixel_unshuffle(padded, d)  # (N, d²·c, h/d + 2, w/d + 2)
        skip = F.conv2d(blocks[:, : d * d], self.skip_weight)
        head = self.head(blocks)
        if self.front is not None and self.front_head is not None:
            pixels = F.pixel_unshuffle(self.front(padded), d)[..., 1:-1, 1:-1]
            head = head + self.front_head(pixels)
        feat = F.leaky_relu(head, self.slope)
        out = skip + self.up(self.body(feat) + feat)
        return F.pixel_shuffle(out, self.num)


_REGISTRY: dict[str, Callable[..., SRModel]] = {
    "srcnn": SRCNN,
    "vdsr": VDSR,
    "paper": PaperNet,
    "paper_unshuffle": PaperUnshuffle,
    "lr": LRNet,
    "block": BlockNet,
}
MODEL_NAMES: tuple[str, ...] = tuple(_REGISTRY)
"""Names :func:`build_model` accepts."""


def build_model(name: str, **kwargs: Any) -> SRModel:
    """Builds a model by registry name.

    Args:
        name: One of :data:`MODEL_NAMES`.
        **kwargs: Constructor arguments.

    Raises:
        ValueError: Unknown name.
    """
    try:
        factory = _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown model {name!r}; expected one of {MODEL_NAMES}") from None
    return factory(**kwargs)


def macs_per_output_pixel(model: SRModel, lr_size: tuple[int, int] = (320, 240)) -> float:
    """Multiply-accumulates per output pixel, counted with forward hooks on the convolutions.

    Args:
        model: The model.
        lr_size: ``(width, height)`` of the low-resolution input; only ``"lr"`` models use it
            (their per-pixel cost depends on the scale). ``"hr"`` models run at 44×44.
    """
    total = 0

    def hook(module: nn.Module, _inputs: Any, output: Tensor) -> None:
        nonlocal total
        assert isinstance(module, nn.Conv2d)
        k = math.prod(module.kernel_size) * module.in_channels // module.groups
        total += output.numel() * k

    handles = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, nn.Conv2d)]
    try:
        if model.input_kind == "lr":
            assert isinstance(model, LRNet | BlockNet)
            x = torch.zeros(1, 1, lr_size[1], lr_size[0])
        else:
            x = torch.zeros(1, 1, 44, 44)
        with torch.no_grad():
            out = model(x)
    finally:
        for h in handles:
            h.remove()
    return float(total) / float(out.shape[-1] * out.shape[-2])
