"""MatchU training targets and losses (paper, Sec. 3.3):

L = λc (λb L_P'Q' + (1 - λb)(L_K'Q' + L_K'P')) + (1 - λc) L_f, with λb = 0.3 and λc = 0.5.

- L_P'Q': circle loss over superpoint pairs; a pair is positive when its patch overlap V (the share of
  points of P's point-to-node group with a corresponding point, under the true pose, in Q's group; eq. 2;
  averaged with the same share seen from Q) exceeds τr, negative when V = 0, and positives are weighted
  by sqrt(V) as in GeoTransformer.
- L_K'Q', L_K'P' (the Bridged Coarse-level Matching terms): circle losses between superpoints and the
  superpixels they project into.
- L_f: negative log-likelihood of Sinkhorn fine matching on the best-overlapping patch pairs.
A network built without RGB has no superpixels: L = λc L_P'Q' + (1 - λc) L_f.

Clouds are in diameter-normalised units; the radii below are fractions of the object diameter.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch.nn import functional as F

from binpick.perception.matchu.network import gather
from binpick.perception.matchu.sinkhorn import log_sinkhorn_dustbin


@dataclass(frozen=True)
class LossConfig:
    overlap_radius: float = 0.04  # points closer than this under the true pose correspond (patch overlap)
    overlap_threshold: float = 0.1  # τr: superpoints whose patches overlap more than this match
    fine_radius: float = 0.04  # fine points closer than this (mutual nearest) match
    visible_radius: float = 0.05  # a model superpoint is visible if an observed point is this close
    fine_pairs: int = 32  # coarse pairs per sample trained with the fine loss
    lambda_bridge: float = 0.3  # λb: the 3D-3D share of the bridged coarse loss (paper: 0.3)
    lambda_coarse: float = 0.5  # λc: the coarse share of the total loss (paper: 0.5)
    log_scale: float = 24.0
    positive_margin: float = 0.1
    negative_margin: float = 1.4
    sinkhorn_iterations: int = 20


def circle_loss(
    features_a: torch.Tensor,
    features_b: torch.Tensor,
    positive: torch.Tensor,
    negative: torch.Tensor,
    weight: torch.Tensor,
    config: LossConfig,
) -> torch.Tensor:
    """Circle loss (as in GeoTransformer) over rows and columns that have at least one positive."""
    distances = torch.sqrt(torch.clamp(2 - 2 * features_a @ features_b.transpose(-1, -2), min=1e-8))
    pos_w = torch.relu(distances - 1e5 * (~positive) - config.positive_margin).detach() * weight
    neg_w = torch.relu(config.negative_margin - (distances + 1e5 * (~negative))).detach()
    pos_term = config.log_scale * (distances - config.positive_margin) * pos_w
    neg_term = config.log_scale * (config.negative_margin - distances) * neg_w
    losses = []
    for dim in (-1, -2):
        has_pos = positive.any(dim=dim) & negative.any(dim=dim)
        if has_pos.any():
            row = (
                torch.nn.functional.softplus(
                    torch.logsumexp(pos_term.masked_fill(~positive, -1e9), dim=dim)
                    + torch.logsumexp(neg_term.masked_fill(~negative, -1e9), dim=dim)
                )
                / config.log_scale
            )
            losses.append(row[has_pos].mean())
    if not losses:
        return features_a.sum() * 0
    return sum(losses) / len(losses)


def transform(T: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    return points @ T[:, :3, :3].transpose(1, 2) + T[:, None, :3, 3]


def project(K: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    uvw = points @ K.transpose(1, 2)
    return uvw[..., :2] / uvw[..., 2:3].clamp_min(1e-6)


@dataclass
class Targets:
    """Ground truth derived from the true pose for one batch."""

    coarse_positive: torch.Tensor  # (B, M, M)
    coarse_negative: torch.Tensor
    coarse_weight: torch.Tensor
    q_pixel: torch.Tensor  # (B, M, P) positives of Q' superpoints among superpixels
    q_pixel_negative: torch.Tensor
    p_pixel: torch.Tensor
    p_pixel_negative: torch.Tensor


def _pixel_targets(
    uv: torch.Tensor, valid: torch.Tensor, grid: int, cell: float
) -> tuple[torch.Tensor, torch.Tensor]:
    cells = torch.floor(uv / cell).long()
    inside = valid & (cells >= 0).all(-1) & (cells < grid).all(-1)
    rows = torch.arange(grid, device=uv.device)
    cy, cx = torch.meshgrid(rows, rows, indexing="ij")
    centres = torch.stack([cx.reshape(-1), cy.reshape(-1)], -1).float()  # (P, 2) cell coordinates
    cell_distance = (cells.unsqueeze(-2).float() - centres).abs().amax(-1)  # (B, M, P) Chebyshev distance
    positive = (cell_distance == 0) & inside.unsqueeze(-1)
    negative = (cell_distance > 1) & inside.unsqueeze(-1)
    return positive, negative


def patch_overlap(batch: dict, radius: float) -> torch.Tensor:
    """V (B, M, M): for superpoints i of P and j of Q, the share of P's point-to-node group i with a
    point of Q's group j within `radius` under the true pose (paper, eq. 2), averaged with the same
    share seen from Q's side, so that both directions of the circle loss see one overlap."""
    model, scene = batch["model"], batch["scene"]
    m = model["superpoints"].shape[1]
    p_cam = transform(batch["T"], model["points"])
    close = (torch.cdist(p_cam, scene["points"]) < radius).float()  # (B, N_P, N_Q)
    group_p = F.one_hot(model["node"], m).float()  # (B, N_P, M)
    group_q = F.one_hot(scene["node"], m).float()
    p_has = (close @ group_q > 0).float()  # (B, N_P, M): point u has a partner in Q's group j
    q_has = (close.transpose(1, 2) @ group_p > 0).float()  # (B, N_Q, M)
    from_p = group_p.transpose(1, 2) @ p_has / group_p.sum(1).clamp_min(1).unsqueeze(-1)
    from_q = group_q.transpose(1, 2) @ q_has / group_q.sum(1).clamp_min(1).unsqueeze(-1)
    return 0.5 * (from_p + from_q.transpose(1, 2))


def build_targets(batch: dict, config: LossConfig, grid: int, crop_size: int) -> Targets:
    model, scene, T = batch["model"], batch["scene"], batch["T"]
    p_centres = transform(T, gather(model["points"], model["superpoints"]))
    q_centres = gather(scene["points"], scene["superpoints"])
    overlap = patch_overlap(batch, config.overlap_radius)
    positive = overlap > config.overlap_threshold
    weight = overlap.sqrt()
    visible = torch.cdist(p_centres, scene["points"]).amin(-1) < config.visible_radius
    cell = crop_size / max(grid, 1)
    q_pos, q_neg = _pixel_targets(project(batch["crop_K"], q_centres), torch.ones_like(visible), grid, cell)
    p_pos, p_neg = _pixel_targets(project(batch["crop_K"], p_centres), visible, grid, cell)
    return Targets(positive, overlap == 0, weight, q_pos, q_neg, p_pos, p_neg)


def fine_patches(outputs: dict, batch: dict, pairs: torch.Tensor, k_fine: int) -> tuple[torch.Tensor, ...]:
    """Fine features and points of the patches of coarse pairs (b, i, j): (n, k, d) and (n, k, 3)."""
    model, scene = batch["model"], batch["scene"]
    b, i, j = pairs.unbind(-1)
    p_index = model["patches"][b, i, :k_fine]
    q_index = scene["patches"][b, j, :k_fine]
    p_feat = outputs["p_fine"][b.unsqueeze(-1), p_index]
    q_feat = outputs["q_fine"][b.unsqueeze(-1), q_index]
    p_pts = model["points"][b.unsqueeze(-1), p_index]
    q_pts = scene["points"][b.unsqueeze(-1), q_index]
    return p_feat, q_feat, p_pts, q_pts, p_index, q_index


def fine_scores(p_feat: torch.Tensor, q_feat: torch.Tensor) -> torch.Tensor:
    return p_feat @ q_feat.transpose(-1, -2) / p_feat.shape[-1] ** 0.5


def fine_loss(
    outputs: dict, batch: dict, targets: Targets, config: LossConfig, k_fine: int, dustbin: torch.Tensor
):
    """Sinkhorn NLL on ground-truth patch pairs; also returns the inlier ratio of its argmax matches."""
    weight = targets.coarse_weight * targets.coarse_positive
    pairs = []
    for b in range(weight.shape[0]):
        flat = weight[b].flatten()
        count = int(min(config.fine_pairs, int((flat > 0).sum())))
        if count == 0:
            continue
        top = torch.topk(flat, count).indices
        m = weight.shape[-1]
        pairs.append(torch.stack([torch.full_like(top, b), top // m, top % m], -1))
    if not pairs:
        zero = outputs["p_fine"].sum() * 0
        return zero, torch.tensor(0.0)
    pairs_t = torch.cat(pairs)
    p_feat, q_feat, p_pts, q_pts, _, _ = fine_patches(outputs, batch, pairs_t, k_fine)
    T = batch["T"][pairs_t[:, 0]]
    p_cam = transform(T, p_pts)
    distance = torch.cdist(p_cam, q_pts)  # (n, k, k)
    nearest_q = distance.argmin(-1)
    nearest_p = distance.argmin(-2)
    rows = torch.arange(k_fine, device=distance.device)
    mutual = nearest_p.gather(1, nearest_q) == rows
    close = distance.gather(2, nearest_q.unsqueeze(-1)).squeeze(-1) < config.fine_radius
    matched = mutual & close  # (n, k) rows of P with a partner
    log_assign = log_sinkhorn_dustbin(fine_scores(p_feat, q_feat), dustbin, config.sinkhorn_iterations)
    gt = torch.zeros_like(log_assign, dtype=torch.bool)
    n_idx, r_idx = torch.nonzero(matched, as_tuple=True)
    gt[n_idx, r_idx, nearest_q[n_idx, r_idx]] = True
    gt[:, :k_fine, k_fine] = ~matched
    col_matched = gt[:, :k_fine, :k_fine].any(1)
    gt[:, k_fine, :k_fine] = ~col_matched
    loss = -(log_assign[gt]).mean()
    prediction = log_assign[:, :k_fine, :k_fine].argmax(-1)
    predicted_distance = distance.gather(2, prediction.unsqueeze(-1)).squeeze(-1)
    confident = log_assign[:, :k_fine, :k_fine].max(-1).values.exp() > 0.2
    inlier_ratio = (
        (predicted_distance[confident] < config.fine_radius * 1.5).float().mean()
        if confident.any()
        else torch.tensor(0.0)
    )
    return loss, inlier_ratio.detach()


def matchu_loss(
    outputs: dict, batch: dict, config: LossConfig, k_fine: int, dustbin: torch.Tensor
) -> dict[str, torch.Tensor]:
    has_pixels = "pixels" in outputs
    grid = round(outputs["pixels"].shape[1] ** 0.5) if has_pixels else 1
    targets = build_targets(batch, config, grid, batch["crop"].shape[-1])
    coarse = circle_loss(
        outputs["p_coarse"],
        outputs["q_coarse"],
        targets.coarse_positive,
        targets.coarse_negative,
        targets.coarse_weight,
        config,
    )
    if has_pixels:
        bridge = circle_loss(
            outputs["q_coarse"],
            outputs["pixels"],
            targets.q_pixel,
            targets.q_pixel_negative,
            torch.ones_like(targets.q_pixel, dtype=outputs["pixels"].dtype),
            config,
        ) + circle_loss(
            outputs["p_coarse"],
            outputs["pixels"],
            targets.p_pixel,
            targets.p_pixel_negative,
            torch.ones_like(targets.p_pixel, dtype=outputs["pixels"].dtype),
            config,
        )
        bridged = config.lambda_bridge * coarse + (1 - config.lambda_bridge) * bridge
    else:
        bridge = coarse * 0
        bridged = coarse
    fine, inlier_ratio = fine_loss(outputs, batch, targets, config, k_fine, dustbin)
    total = config.lambda_coarse * bridged + (1 - config.lambda_coarse) * fine
    return {
        "loss": total,
        "coarse": coarse.detach(),
        "bridge": bridge.detach(),
        "fine": fine.detach(),
        "inlier_ratio": inlier_ratio,
    }
