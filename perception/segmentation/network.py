"""A small encoder-decoder for class-agnostic instance segmentation of unseen objects from RGB-D.

Three heads, predicted at half the input resolution and upsampled to it (bilinear), as in
Panoptic-DeepLab's bottom-up instance branch: a foreground logit (object or not), an instance-centre
heatmap (a Gaussian at each visible instance's centre) and, for every foreground pixel, the offset to
its instance's centre. Instances are the heatmap's peaks;
each foreground pixel joins the peak its offset points to (`perception.segmentation.grouping`).
Nothing in it knows any object: it is trained on training-split objects and segments any shape.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from binpick.perception.segmentation.inputs import CHANNELS

OFFSET_SCALE = 32.0  # pixels per unit of the offset head's output


@dataclass(frozen=True)
class SegNetConfig:
    stem_width: int = 24  # a strided convolution to 1/2 first: full resolution costs most, adds least
    widths: tuple[int, ...] = (32, 64, 96, 128)  # channels at 1/2, 1/4, 1/8, 1/16
    decoder_width: int = 32
    centre_prior: float = 0.01  # initial heatmap probability (CenterNet's bias initialisation)


def _block(c_in: int, c_out: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
        nn.Conv2d(c_out, c_out, 3, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class SegNet(nn.Module):
    """(B, CHANNELS, H, W) -> dict of foreground (B, H, W) logits, centre (B, H, W) logits and offsets
    (B, 2, H, W) in pixels (dx, dy). H and W must be multiples of 32."""

    def __init__(self, config: SegNetConfig | None = None) -> None:
        super().__init__()
        self.config = config or SegNetConfig()
        widths = self.config.widths
        self.stem = nn.Sequential(
            nn.Conv2d(CHANNELS, self.config.stem_width, 3, stride=2, padding=1, bias=False),
            nn.BatchNorm2d(self.config.stem_width),
            nn.ReLU(inplace=True),
        )
        self.encoder = nn.ModuleList(
            [_block(self.config.stem_width, widths[0])]
            + [_block(widths[i - 1], widths[i], stride=2) for i in range(1, len(widths))]
        )
        d = self.config.decoder_width
        self.lateral = nn.ModuleList([nn.Conv2d(w, d, 1) for w in widths])
        self.fuse = nn.ModuleList([_block(2 * d, d) for _ in widths[:-1]])
        self.heads = nn.Sequential(nn.Conv2d(d, d, 3, padding=1), nn.ReLU(inplace=True), nn.Conv2d(d, 4, 1))
        with torch.no_grad():
            self.heads[-1].bias[1] = float(
                math.log(self.config.centre_prior / (1 - self.config.centre_prior))
            )

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        size = x.shape[-2:]
        x = self.stem(x)
        features = []
        for stage in self.encoder:
            x = stage(x)
            features.append(x)
        y = self.lateral[-1](features[-1])
        for level in range(len(features) - 2, -1, -1):
            skip = self.lateral[level](features[level])
            y = F.interpolate(y, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            y = self.fuse[level](torch.cat([y, skip], dim=1))
        out = F.interpolate(self.heads(y).float(), size=size, mode="bilinear", align_corners=False)
        return {"foreground": out[:, 0], "centre": out[:, 1], "offset": out[:, 2:] * OFFSET_SCALE}
