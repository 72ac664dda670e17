"""The MatchU network: Fuse-Describe-Match, sized for a CPU.

- 3D encoder (RoITr-style, rotation invariant): per-point MLP over point pair features with the k nearest
  neighbours, then local attention from each superpoint over its patch with PPF positional terms. By
  default the 3D branch sees geometry only (`colors_in_3d=False`); colour enters through the 2D encoder
  and the fusion, as in the paper.
- 2D encoder: a small ResNet-FPN to 1/8 resolution with 2D sine positional encoding (DETR).
- Latent Fusion Attention Module (paper, Fig. 2b): a 3D-to-2D block (a Global Transformer over P' and
  Q', then the superpixels K' fused with Q' and then with P' by Latent Fusion Transformers) and a
  2D-to-3D block (P' and Q' each fused with K' by a Latent Fusion Transformer, then a Global
  Transformer co-injects P' and Q'). A Latent Fusion Transformer stacks `fusion_layers` (g) pairs of
  linear self- and cross-attention (LoFTR); 3D tokens carry PPF positional terms (PPFs to their nearest
  superpoints), superpixels the sine encoding. A Global Transformer stacks `global_layers` pairs of
  softmax self-attention, biased by the PPFs between superpoints (RoITr), and cross-attention both ways.
- Decoder: fine point features from the point level and their superpoint (point-to-node grouping).
- `rgb=False` builds the geometry-only network (no 2D encoder, no fusion): the honest RGB ablation is
  a network trained that way, not a colour mask at test time.
Only distances and angles enter the 3D branch, so descriptors are invariant to rigid motions.

`fusion="v1"` keeps the first shipped design (one linear cross-attention per fusion step, a distance
bias, colours in the 3D branch) so that its checkpoint still loads for comparison.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from torch import nn
from torch.nn import functional as F


@dataclass(frozen=True)
class NetworkConfig:
    d_point: int = 64
    d_model: int = 128
    d_fine: int = 64
    heads: int = 4
    local_layers: int = 2
    image_channels: tuple[int, int, int] = (32, 64, 128)
    fusion_layers: int = 2  # g: self + cross attention pairs per Latent Fusion Transformer
    global_layers: int = 2  # self + cross attention pairs per Global Transformer
    position_neighbours: int = 8  # superpoints whose PPFs give a superpoint its positional term
    colors_in_3d: bool = False  # the paper's 3D branch is geometric; True = "RoITr w/ RGB init"
    rgb: bool = True  # False: geometry only (no 2D encoder, no fusion, no bridged loss)
    fusion: str = "lft"  # "lft" (the paper's) or "v1" (the first shipped checkpoint's)

    def as_dict(self) -> dict:
        return asdict(self)


def gather(features: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """features (B, N, C), index (B, ...) -> (B, ..., C)."""
    batch = features.shape[0]
    flat = index.reshape(batch, -1)
    out = torch.gather(features, 1, flat.unsqueeze(-1).expand(-1, -1, features.shape[-1]))
    return out.reshape(*index.shape, features.shape[-1])


def point_pair_features(
    p_ref: torch.Tensor, n_ref: torch.Tensor, p_nb: torch.Tensor, n_nb: torch.Tensor, radius: float
) -> torch.Tensor:
    """PPF (|d| / radius, cos(n1, d), cos(n2, d), cos(n1, n2)) of references (B, M, 3) against
    neighbours (B, M, K, 3); `radius` brings the distance term to order one, the three cosines are
    true cosines (the angle terms of a coincident pair are 0)."""
    d = p_nb - p_ref.unsqueeze(2)
    distance = d.norm(dim=-1, keepdim=True)
    unit = d / distance.clamp_min(1e-12)
    n1 = n_ref.unsqueeze(2).expand_as(n_nb)
    return torch.cat(
        [
            distance / radius,
            (n1 * unit).sum(-1, keepdim=True),
            (n_nb * unit).sum(-1, keepdim=True),
            (n1 * n_nb).sum(-1, keepdim=True),
        ],
        dim=-1,
    )


POINT_RADIUS = 0.05  # typical neighbour distance at 1024 points on a unit-diameter object
PATCH_RADIUS = 0.15  # typical patch extent


class PPFEmbedding(nn.Sequential):
    """An MLP (no norm) fed point-pair features computed at `radius` (`point_pair_features`).

    The radius is kept so that weights trained before the cosine fix (which entered cos(n1, d) and
    cos(n2, d) multiplied by the radius) can be carried over exactly (`checkpoint.adopt_scaled_ppf`).
    """

    def __init__(self, radius: float, *sizes: int) -> None:
        super().__init__(*mlp(4, *sizes, norm=False))
        self.radius = radius


def mlp(*sizes: int, norm: bool = True) -> nn.Sequential:
    """Linear layers with GELU (and LayerNorm when `norm`) between them."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers += [nn.LayerNorm(sizes[i + 1]), nn.GELU()] if norm else [nn.GELU()]
    return nn.Sequential(*layers)


class CloudNorm(nn.Module):
    """Normalise each channel over the points of a cloud (like instance norm), with a learned affine.

    Smooth surfaces give nearly identical local PPFs, so raw features differ little between points; this
    keeps the differences from being drowned by the shared component.
    """

    def __init__(self, d: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.ones(d))
        self.bias = nn.Parameter(torch.zeros(d))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        mean = x.mean(dim=1, keepdim=True)
        std = x.std(dim=1, keepdim=True)
        return (x - mean) / (std + 1e-5) * self.weight + self.bias


class LocalAttention(nn.Module):
    """A superpoint attends over its patch; PPFs between superpoint and patch points act as positions."""

    def __init__(self, d: int, d_point: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(d, d)
        self.kv = nn.Linear(d_point, 2 * d)
        self.pos = PPFEmbedding(PATCH_RADIUS, d // 2, 2 * d)
        self.out = nn.Linear(d, d)
        self.norm1, self.norm2 = nn.LayerNorm(d), nn.LayerNorm(d)
        self.ffn = mlp(d, 2 * d, d)

    def forward(self, h: torch.Tensor, patch_feats: torch.Tensor, ppf: torch.Tensor) -> torch.Tensor:
        batch, m, k, _ = patch_feats.shape
        d = h.shape[-1]
        key, value = (self.kv(patch_feats) + self.pos(ppf)).chunk(2, dim=-1)
        q = self.q(self.norm1(h)).view(batch, m, self.heads, 1, d // self.heads)
        key = key.view(batch, m, k, self.heads, d // self.heads).transpose(2, 3)
        value = value.view(batch, m, k, self.heads, d // self.heads).transpose(2, 3)
        attention = torch.softmax((q * key).sum(-1) / math.sqrt(d // self.heads), dim=-1)  # (B, M, H, K)
        message = (attention.unsqueeze(-1) * value).sum(-2).reshape(batch, m, d)
        h = h + self.out(message)
        return h + self.ffn(self.norm2(h))


class PointEncoder(nn.Module):
    """Rotation-invariant point and superpoint descriptors from PPFs and colours."""

    def __init__(self, config: NetworkConfig) -> None:
        super().__init__()
        self.ppf_mlp = PPFEmbedding(POINT_RADIUS, 32, config.d_point)
        self.ppf_norm = CloudNorm(config.d_point)
        self.colors = config.colors_in_3d
        self.point_mlp = mlp(config.d_point + (3 if self.colors else 0), config.d_point, config.d_point)
        self.point_norm = CloudNorm(config.d_point)
        self.init = nn.Linear(config.d_point, config.d_model)
        self.super_norm = CloudNorm(config.d_model)
        self.layers = nn.ModuleList(
            [LocalAttention(config.d_model, config.d_point, config.heads) for _ in range(config.local_layers)]
        )

    def forward(self, cloud: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        points, normals = cloud["points"], cloud["normals"]
        neighbours = gather(points, cloud["knn"])
        ppf = point_pair_features(points, normals, neighbours, gather(normals, cloud["knn"]), POINT_RADIUS)
        point_feats = self.ppf_norm(self.ppf_mlp(ppf).max(dim=2).values)
        if self.colors:
            point_feats = torch.cat([point_feats, cloud["colors"]], dim=-1)
        point_feats = self.point_norm(self.point_mlp(point_feats))
        centres = gather(points, cloud["superpoints"])
        centre_normals = gather(normals, cloud["superpoints"])
        patch_ppf = point_pair_features(
            centres,
            centre_normals,
            gather(points, cloud["patches"]),
            gather(normals, cloud["patches"]),
            PATCH_RADIUS,
        )
        patch_feats = gather(point_feats, cloud["patches"])  # (B, M, K, d_point)
        h = self.init(patch_feats).max(dim=2).values
        for layer in self.layers:
            h = layer(h, patch_feats, patch_ppf)
        return point_feats, self.super_norm(h)


class ResidualBlock(nn.Module):
    def __init__(self, c_in: int, c_out: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False)
        self.bn1 = nn.GroupNorm(8, c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.bn2 = nn.GroupNorm(8, c_out)
        self.skip = (
            nn.Sequential()
            if stride == 1 and c_in == c_out
            else nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride, bias=False), nn.GroupNorm(8, c_out))
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.bn1(self.conv1(x)))
        return F.relu(self.bn2(self.conv2(y)) + self.skip(x))


class ImageEncoder(nn.Module):
    """ResNet-FPN: 1/2, 1/4, 1/8 stages, merged top-down into d_model channels at 1/8."""

    def __init__(self, config: NetworkConfig) -> None:
        super().__init__()
        c1, c2, c3 = config.image_channels
        self.stage1 = nn.Sequential(
            nn.Conv2d(4, c1, 5, 2, 2, bias=False), nn.GroupNorm(8, c1), nn.ReLU(), ResidualBlock(c1, c1, 1)
        )
        self.stage2 = nn.Sequential(ResidualBlock(c1, c2, 2), ResidualBlock(c2, c2, 1))
        self.stage3 = nn.Sequential(ResidualBlock(c2, c3, 2), ResidualBlock(c3, c3, 1))
        self.lateral2 = nn.Conv2d(c2, config.d_model, 1)
        self.lateral3 = nn.Conv2d(c3, config.d_model, 1)
        self.smooth = nn.Conv2d(config.d_model, config.d_model, 3, 2, 1)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        x1 = self.stage1(image)
        x2 = self.stage2(x1)
        x3 = self.stage3(x2)
        top = self.lateral3(x3)
        merged = self.lateral2(x2) + F.interpolate(
            top, size=x2.shape[-2:], mode="bilinear", align_corners=False
        )
        return self.smooth(merged) + top  # (B, d, S/8, S/8)


def sine_positional_encoding(d: int, height: int, width: int, device: torch.device) -> torch.Tensor:
    """DETR-style 2D sine encoding, (H * W, d)."""
    quarter = d // 4
    freq = 1.0 / (10000 ** (torch.arange(quarter, device=device, dtype=torch.float32) / quarter))
    ys = torch.arange(height, device=device, dtype=torch.float32)[:, None] * freq[None]
    xs = torch.arange(width, device=device, dtype=torch.float32)[:, None] * freq[None]
    pe_y = torch.cat([ys.sin(), ys.cos()], dim=-1)[:, None, :].expand(height, width, 2 * quarter)
    pe_x = torch.cat([xs.sin(), xs.cos()], dim=-1)[None, :, :].expand(height, width, 2 * quarter)
    return torch.cat([pe_y, pe_x], dim=-1).reshape(height * width, d)


class Attention(nn.Module):
    """Multi-head attention, softmax (with an optional additive bias) or linear (elu + 1 feature map)."""

    def __init__(self, d: int, heads: int, linear: bool = False) -> None:
        super().__init__()
        self.heads, self.linear = heads, linear
        self.q, self.k, self.v, self.out = (nn.Linear(d, d) for _ in range(4))
        self.norm_q, self.norm_kv, self.norm_ffn = nn.LayerNorm(d), nn.LayerNorm(d), nn.LayerNorm(d)
        self.ffn = mlp(d, 2 * d, d)

    def forward(
        self,
        x: torch.Tensor,
        source: torch.Tensor,
        bias: torch.Tensor | None = None,
        x_pos: torch.Tensor | None = None,
        source_pos: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """`x` attends to `source`; positions (if given) are added to queries and keys, not values."""
        batch, n, d = x.shape
        h = self.heads
        xn = self.norm_q(x)
        q = self.q(xn if x_pos is None else xn + x_pos).view(batch, n, h, d // h).transpose(1, 2)
        s = self.norm_kv(source)
        k = self.k(s if source_pos is None else s + source_pos).view(batch, -1, h, d // h).transpose(1, 2)
        v = self.v(s).view(batch, -1, h, d // h).transpose(1, 2)
        if self.linear:
            q, k = F.elu(q) + 1, F.elu(k) + 1
            kv = torch.einsum("bhnd,bhne->bhde", k, v)
            normaliser = 1.0 / (torch.einsum("bhnd,bhd->bhn", q, k.sum(dim=2)) + 1e-6)
            message = torch.einsum("bhnd,bhde,bhn->bhne", q, kv, normaliser)
        else:
            logits = q @ k.transpose(-1, -2) / math.sqrt(d // h)
            if bias is not None:
                logits = logits + bias
            message = torch.softmax(logits, dim=-1) @ v
        x = x + self.out(message.transpose(1, 2).reshape(batch, n, d))
        return x + self.ffn(self.norm_ffn(x))


class GlobalTransformer(nn.Module):
    """Self-attention in each cloud (distance-biased, rotation invariant) then cross-attention both ways."""

    def __init__(self, d: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.distance_bias = mlp(1, 16, heads, norm=False)
        self.self_attention = Attention(d, heads)
        self.cross_attention = Attention(d, heads)

    def bias(self, centres: torch.Tensor) -> torch.Tensor:
        distances = torch.cdist(centres, centres).unsqueeze(-1)
        return self.distance_bias(distances).permute(0, 3, 1, 2)  # (B, H, M, M)

    def forward(self, p: torch.Tensor, q: torch.Tensor, bias_p: torch.Tensor, bias_q: torch.Tensor):
        p = self.self_attention(p, p, bias_p)
        q = self.self_attention(q, q, bias_q)
        return self.cross_attention(p, q), self.cross_attention(q, p)


def superpoint_ppf(centres: torch.Tensor, normals: torch.Tensor) -> torch.Tensor:
    """PPFs between every pair of superpoints, (B, M, M, 4): rotation-invariant relative positions."""
    m = centres.shape[1]
    return point_pair_features(
        centres,
        normals,
        centres.unsqueeze(1).expand(-1, m, -1, -1),
        normals.unsqueeze(1).expand(-1, m, -1, -1),
        PATCH_RADIUS,
    )


class SuperpointPosition(nn.Module):
    """A superpoint's positional term: its PPFs to its nearest superpoints, embedded and max-pooled.
    Pose-agnostic (RoITr's use of PPFs as positions), local, so a partial view and the full model agree."""

    def __init__(self, d: int, neighbours: int) -> None:
        super().__init__()
        self.neighbours = neighbours
        self.embed = PPFEmbedding(PATCH_RADIUS, d // 2, d)

    def forward(self, ppf: torch.Tensor) -> torch.Tensor:
        distance = ppf[..., 0]
        k = min(self.neighbours + 1, distance.shape[-1])
        nearest = distance.topk(k, dim=-1, largest=False).indices[..., 1:]  # (B, M, k-1), not itself
        local = torch.gather(ppf, 2, nearest.unsqueeze(-1).expand(-1, -1, -1, 4))
        return self.embed(local).max(dim=2).values


class PairedGlobalTransformer(nn.Module):
    """RoITr-style global transformer: `layers` x (PPF-biased self-attention in each cloud, then
    cross-attention both ways)."""

    def __init__(self, d: int, heads: int, layers: int) -> None:
        super().__init__()
        self.ppf_bias = PPFEmbedding(PATCH_RADIUS, 16, heads)
        self.self_layers = nn.ModuleList([Attention(d, heads) for _ in range(layers)])
        self.cross_layers = nn.ModuleList([Attention(d, heads) for _ in range(layers)])

    def bias(self, ppf: torch.Tensor) -> torch.Tensor:
        return self.ppf_bias(ppf).permute(0, 3, 1, 2)  # (B, H, M, M)

    def forward(self, p, q, ppf_p, ppf_q, pos_p, pos_q):
        bias_p, bias_q = self.bias(ppf_p), self.bias(ppf_q)
        for self_attention, cross_attention in zip(self.self_layers, self.cross_layers, strict=True):
            p = self_attention(p, p, bias_p, pos_p, pos_p)
            q = self_attention(q, q, bias_q, pos_q, pos_q)
            p, q = cross_attention(p, q, None, pos_p, pos_q), cross_attention(q, p, None, pos_q, pos_p)
        return p, q


class LatentFusionTransformer(nn.Module):
    """g x (linear self-attention, linear cross-attention to the other modality), as in the paper."""

    def __init__(self, d: int, heads: int, layers: int) -> None:
        super().__init__()
        self.self_layers = nn.ModuleList([Attention(d, heads, linear=True) for _ in range(layers)])
        self.cross_layers = nn.ModuleList([Attention(d, heads, linear=True) for _ in range(layers)])

    def forward(self, x, x_pos, source, source_pos):
        for self_attention, cross_attention in zip(self.self_layers, self.cross_layers, strict=True):
            x = self_attention(x, x, None, x_pos, x_pos)
            x = cross_attention(x, source, None, x_pos, source_pos)
        return x


class MatchUNet(nn.Module):
    """Fuse-Describe-Match: descriptors of P and Q superpoints and fine points, fused with the RGB crop."""

    def __init__(self, config: NetworkConfig | None = None) -> None:
        super().__init__()
        self.config = config or NetworkConfig()
        c = self.config
        if c.fusion not in ("lft", "v1"):
            raise ValueError(f"unknown fusion '{c.fusion}'; expected 'lft' or 'v1'")
        self.point_encoder = PointEncoder(c)
        if c.fusion == "v1":
            self.image_encoder = ImageEncoder(c)
            self.pre_global = GlobalTransformer(c.d_model, c.heads)
            self.pixels_from_q = Attention(c.d_model, c.heads, linear=True)
            self.pixels_from_p = Attention(c.d_model, c.heads, linear=True)
            self.p_from_pixels = Attention(c.d_model, c.heads, linear=True)
            self.q_from_pixels = Attention(c.d_model, c.heads, linear=True)
            self.post_global = GlobalTransformer(c.d_model, c.heads)
        else:
            self.position = SuperpointPosition(c.d_model, c.position_neighbours)
            self.pre_global = PairedGlobalTransformer(c.d_model, c.heads, c.global_layers)
            if c.rgb:
                self.image_encoder = ImageEncoder(c)
                self.pixels_from_q = LatentFusionTransformer(c.d_model, c.heads, c.fusion_layers)
                self.pixels_from_p = LatentFusionTransformer(c.d_model, c.heads, c.fusion_layers)
                self.p_from_pixels = LatentFusionTransformer(c.d_model, c.heads, c.fusion_layers)
                self.q_from_pixels = LatentFusionTransformer(c.d_model, c.heads, c.fusion_layers)
                self.post_global = PairedGlobalTransformer(c.d_model, c.heads, c.global_layers)
                self.pixel_head = nn.Linear(c.d_model, c.d_model)
        if c.fusion == "v1":
            self.pixel_head = nn.Linear(c.d_model, c.d_model)
        self.coarse_norm = CloudNorm(c.d_model)
        self.coarse_head = nn.Linear(c.d_model, c.d_model)
        self.fine_decoder = mlp(c.d_point + c.d_model, c.d_model, c.d_fine)
        self.dustbin = nn.Parameter(torch.tensor(1.0))

    def encode_model(self, model: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """What the network computes from the CAD cloud P alone (its point and superpoint descriptors
        and, with the LFT fusion, its superpoint PPFs and positions): the same for every observation of
        a model, so an estimator computes it once per model and passes it to `forward`."""
        p_points, p_super = self.point_encoder(model)
        encoding = {"points": p_points, "super": p_super}
        if self.config.fusion == "lft":
            ppf = superpoint_ppf(
                gather(model["points"], model["superpoints"]), gather(model["normals"], model["superpoints"])
            )
            encoding.update(ppf=ppf, pos=self.position(ppf))
        return encoding

    def forward(
        self,
        batch: dict[str, dict[str, torch.Tensor] | torch.Tensor],
        model_encoding: dict[str, torch.Tensor] | None = None,
    ) -> dict[str, torch.Tensor]:
        """Descriptors for a batch; `model_encoding` (`encode_model(batch["model"])`, kept from an
        earlier call) skips encoding P again."""
        model, scene = batch["model"], batch["scene"]
        if model_encoding is None:
            model_encoding = self.encode_model(model)
        p_points, p_super = model_encoding["points"], model_encoding["super"]
        q_points, q_super = self.point_encoder(scene)
        if self.config.fusion == "v1":
            p_super, q_super, pixels = self._fuse_v1(batch, p_super, q_super)
        else:
            p_super, q_super, pixels = self._fuse(batch, p_super, q_super, model_encoding)
        p_fine = self.fine_decoder(torch.cat([p_points, gather(p_super, model["node"])], dim=-1))
        q_fine = self.fine_decoder(torch.cat([q_points, gather(q_super, scene["node"])], dim=-1))
        out = {
            "p_coarse": F.normalize(self.coarse_head(self.coarse_norm(p_super)), dim=-1),
            "q_coarse": F.normalize(self.coarse_head(self.coarse_norm(q_super)), dim=-1),
            "p_fine": p_fine,
            "q_fine": q_fine,
        }
        if pixels is not None:
            out["pixels"] = F.normalize(self.pixel_head(pixels), dim=-1)
        return out

    def _pixels(self, crop: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        image = self.image_encoder(crop)
        _b, d, hh, ww = image.shape
        return image.flatten(2).transpose(1, 2), sine_positional_encoding(d, hh, ww, image.device)

    def _fuse(self, batch, p_super, q_super, model_encoding):
        """The paper's Latent Fusion Attention Module (or, without RGB, one Global Transformer)."""
        scene = batch["scene"]
        ppf_p, pos_p = model_encoding["ppf"], model_encoding["pos"]
        ppf_q = superpoint_ppf(
            gather(scene["points"], scene["superpoints"]), gather(scene["normals"], scene["superpoints"])
        )
        pos_q = self.position(ppf_q)
        # 3D-to-2D: a Global Transformer over P' and Q', then K' fused with Q' and then with P'.
        p_super, q_super = self.pre_global(p_super, q_super, ppf_p, ppf_q, pos_p, pos_q)
        if not self.config.rgb:
            return p_super, q_super, None
        pixels, pos_k = self._pixels(batch["crop"])
        pixels = self.pixels_from_q(pixels, pos_k, q_super, pos_q)
        pixels = self.pixels_from_p(pixels, pos_k, p_super, pos_p)
        # 2D-to-3D: P' and Q' each fused with K', then a Global Transformer co-injects them.
        p_super = self.p_from_pixels(p_super, pos_p, pixels, pos_k)
        q_super = self.q_from_pixels(q_super, pos_q, pixels, pos_k)
        p_super, q_super = self.post_global(p_super, q_super, ppf_p, ppf_q, pos_p, pos_q)
        return p_super, q_super, pixels

    def _fuse_v1(self, batch, p_super, q_super):
        """The first shipped fusion: one linear cross-attention per step, distance-biased globals."""
        model, scene = batch["model"], batch["scene"]
        pixels, pos_k = self._pixels(batch["crop"])
        pixels = pixels + pos_k
        centres_p = gather(model["points"], model["superpoints"])
        centres_q = gather(scene["points"], scene["superpoints"])
        p_super, q_super = self.pre_global(
            p_super, q_super, self.pre_global.bias(centres_p), self.pre_global.bias(centres_q)
        )
        pixels = self.pixels_from_q(pixels, q_super)
        pixels = self.pixels_from_p(pixels, p_super)
        p_super = self.p_from_pixels(p_super, pixels)
        q_super = self.q_from_pixels(q_super, pixels)
        p_super, q_super = self.post_global(
            p_super, q_super, self.post_global.bias(centres_p), self.post_global.bias(centres_q)
        )
        return p_super, q_super, pixels
