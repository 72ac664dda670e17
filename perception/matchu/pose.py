"""From network outputs to a pose: top-kappa coarse matches, Sinkhorn fine correspondences, RANSAC over
Kabsch fits for each hypothesis, 3D + RGB + free-space verification, optional ICP."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from binpick.perception.fit import facing_pixels, in_front
from binpick.perception.matchu.inputs import CloudInputs, MatchUInputs
from binpick.perception.matchu.losses import fine_patches, fine_scores
from binpick.perception.matchu.sinkhorn import log_sinkhorn_dustbin
from binpick.perception.pointcloud import Cloud


@dataclass(frozen=True)
class PoseConfig:
    kappa: int = 128  # coarse matches kept
    # Temperature of the dual softmax over coarse descriptor similarities (cosines in [-1, 1]).
    matching_temperature: float = 0.1
    hypotheses: int = 20
    ransac_iterations: int = 200
    # How the hypotheses are drawn: "halves" (each the best RANSAC on a random half of the matches) or
    # "distinct" (the top poses over all hypotheses x ransac_iterations minimal samples that differ from
    # each other by `distinct_rotation_deg` or `distinct_translation` of the diameter: non-maximum
    # suppression in pose space, `distinct_hypotheses`).
    sampling: str = "halves"
    distinct_rotation_deg: float = 15.0
    distinct_translation: float = 0.1
    inlier_threshold: float = 0.05  # fraction of the diameter
    min_confidence: float = 0.05
    verify_threshold: float = 0.03  # fraction of the diameter, 3D agreement
    # A chosen pose whose visible surface lies in front of what the camera saw on more than this share of
    # it is also tried moved back onto the observed surface (`onto_visible_surface`).
    max_free_space_violation: float = 0.2
    color_sigma: float = 0.15
    icp: bool = True
    # The chosen pose is also tried turned by each of the shape's own symmetries (objects.symmetry: a box
    # upside down, a can about its axis, continuous axes in `symmetry_steps` steps): the geometry cannot
    # tell those apart, the colours can, and verification keeps the best.
    symmetry_turns: bool = False
    symmetry_steps: int = 12
    # Verification and ICP use at most this many of the observed points (evenly spaced in scan order,
    # so spread over the mask); None: all of them (a median 4,400 per part in the validation bins).
    max_observed_points: int | None = None
    # The chosen pose is also tried turned 180 deg about each principal axis of the model (and refined):
    # the flips of near-symmetric parts that are no exact symmetry of the mesh (`principal_flips`).
    principal_flips: bool = False
    # Verification and ICP compare the posed model with the first this many of the model's dense
    # visible-surface samples (`ObjectModel.visible_surface`), its 3D term with all of them; 0: with the
    # network's 1,024 model points, whose spacing alone puts half of a right pose's observed points
    # beyond the 3D threshold on a 10 cm ramekin.
    surface_points: int = 0


MIN_CORRESPONDENCES = 12


def correspondences(
    outputs: dict,
    batch: dict,
    net_dustbin: torch.Tensor,
    kappa: int,
    k_fine: int,
    min_confidence: float,
    temperature: float = PoseConfig.matching_temperature,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fine correspondences (model index, scene index, weight) of sample 0."""
    similarity = outputs["p_coarse"][0] @ outputs["q_coarse"][0].T
    scores = torch.softmax(similarity / temperature, 0) * torch.softmax(similarity / temperature, 1)
    top = torch.topk(scores.flatten(), min(kappa, scores.numel())).indices
    m = scores.shape[1]
    pairs = torch.stack([torch.zeros_like(top), top // m, top % m], -1)
    p_feat, q_feat, _, _, p_index, q_index = fine_patches(outputs, batch, pairs, k_fine)
    assign = log_sinkhorn_dustbin(fine_scores(p_feat, q_feat), net_dustbin)[:, :k_fine, :k_fine].exp()
    best_q = assign.argmax(-1)
    best_p = assign.argmax(-2)
    rows = torch.arange(k_fine)
    mutual = best_p.gather(1, best_q) == rows
    confidence = assign.max(-1).values * scores.flatten()[top][:, None].sqrt()
    keep = mutual & (assign.max(-1).values > min_confidence)
    if int(keep.sum()) < MIN_CORRESPONDENCES:  # unsure network: fall back to the best mutual matches
        ranked = torch.where(mutual, confidence, torch.full_like(confidence, -1.0)).flatten()
        best = torch.topk(ranked, min(MIN_CORRESPONDENCES * 2, int(mutual.sum()))).indices
        keep = torch.zeros_like(keep).flatten()
        keep[best] = True
        keep = keep.view_as(mutual)
    model_idx = p_index[keep].numpy()
    scene_idx = q_index.gather(1, best_q)[keep].numpy()
    weights = confidence[keep].numpy()
    # One correspondence per (model, scene) pair, keeping its best weight.
    key = model_idx * 100_000 + scene_idx
    order = np.lexsort((-weights, key))
    first = np.ones(len(order), dtype=bool)
    first[1:] = key[order[1:]] != key[order[:-1]]
    chosen = order[first]
    return model_idx[chosen], scene_idx[chosen], weights[chosen]


def kabsch(source: np.ndarray, target: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Batched weighted Kabsch: (..., n, 3) -> (..., 4, 4) mapping source onto target."""
    if weights is None:
        weights = np.ones(source.shape[:-1])
    w = weights / weights.sum(-1, keepdims=True)
    mu_s = (w[..., None] * source).sum(-2)
    mu_t = (w[..., None] * target).sum(-2)
    cov = np.einsum("...n,...ni,...nj->...ij", w, source - mu_s[..., None, :], target - mu_t[..., None, :])
    u, _, vt = np.linalg.svd(cov)
    sign = np.sign(np.linalg.det(np.swapaxes(vt, -1, -2) @ np.swapaxes(u, -1, -2)))
    correction = np.zeros(cov.shape)
    correction[..., 0, 0] = correction[..., 1, 1] = 1
    correction[..., 2, 2] = sign
    rotation = np.swapaxes(vt, -1, -2) @ correction @ np.swapaxes(u, -1, -2)
    pose = np.zeros((*cov.shape[:-2], 4, 4))
    pose[..., :3, :3] = rotation
    pose[..., :3, 3] = mu_t - np.einsum("...ij,...j->...i", rotation, mu_s)
    pose[..., 3, 3] = 1
    return pose


def weighted_triplets(weights: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """`count` draws of 3 distinct indices, each drawn in proportion to its weight among those left
    (sampling without replacement), all at once: the 3 largest of log(weight) + Gumbel noise per draw
    (the Gumbel top-k trick; the same distribution as drawing one index after another; for 200 draws
    measured 24x faster than as many `rng.choice` calls from 50 weights, 6x from 300, 2x from 1,000)."""
    with np.errstate(divide="ignore"):
        log_weights = np.log(np.asarray(weights, dtype=np.float64))
    keys = log_weights[None, :] + rng.gumbel(size=(count, len(weights)))
    return np.argpartition(-keys, 2, axis=1)[:, :3]


def ransac(
    source: np.ndarray,
    target: np.ndarray,
    weights: np.ndarray,
    threshold: float,
    iterations: int,
    rng: np.random.Generator,
) -> tuple[np.ndarray, int]:
    """Best pose (refit on inliers) of minimal 3-point Kabsch samples drawn by weight."""
    n = len(source)
    if n < 3:
        return np.eye(4), 0
    samples = weighted_triplets(weights, iterations, rng)
    poses = kabsch(source[samples], target[samples])
    moved = np.einsum("kij,nj->kni", poses[:, :3, :3], source) + poses[:, None, :3, 3]
    inliers = np.linalg.norm(moved - target[None], axis=-1) < threshold
    best = int(np.argmax((inliers * weights[None]).sum(-1)))
    mask = inliers[best]
    if mask.sum() >= 3:
        return kabsch(source[mask], target[mask], weights[mask]), int(mask.sum())
    return poses[best], int(mask.sum())


def _verified_surface(inputs: MatchUInputs) -> Cloud | CloudInputs:
    """The model points verification projects: the visible-surface samples where there are some."""
    return inputs.model if inputs.surface is None else inputs.surface


def _facing_pixels(pose: np.ndarray, inputs: MatchUInputs, obs, shape: tuple[int, int]):
    """The posed model's camera-facing points that project into the image: (pixel u, v; depth z;
    their index among the verified surface's points)."""
    model = _verified_surface(inputs)
    posed = model.points @ pose[:3, :3].T + pose[:3, 3]
    return facing_pixels(posed, model.normals @ pose[:3, :3].T, obs.K, shape)


def free_space_violation(
    pose: np.ndarray, inputs: MatchUInputs, obs, config: PoseConfig
) -> tuple[float, float]:
    """(fraction, median depth) of the posed model's camera-facing points that lie in front of what the
    camera saw at their pixel, by more than twice the verification threshold: the camera would have
    seen the model there. A right pose violates none (what the camera saw is the model's surface or
    something in front of it); a flat part placed on the far side of its own visible face (its bottom
    on the observed top: the same points, one thickness nearer the camera) violates all of them."""
    uv, z, _ = _facing_pixels(pose, inputs, obs, obs.depth.shape)
    return in_front(obs.depth[uv[:, 1], uv[:, 0]], z, 2 * config.verify_threshold * inputs.diameter)


def verify(pose: np.ndarray, inputs: MatchUInputs, obs, mask: np.ndarray, config: PoseConfig) -> float:
    """3D agreement of the observed points with the posed model, times RGB agreement of the projected
    model colours with the image inside the mask, times the share of the model's visible surface that
    the camera did not see through (`free_space_violation`)."""
    diameter = inputs.diameter
    # Distances from the observed points to the posed model, measured in the model's frame (rigid
    # motions keep them) so that one tree of the model serves every hypothesis. Only whether a model
    # point lies within the threshold matters: the bound prunes the tree's search.
    observed_in_model = (inputs.scene_full.points - pose[:3, 3]) @ pose[:3, :3]
    tree = inputs.model.tree if inputs.surface_tree is None else inputs.surface_tree
    distance, _ = tree.query(observed_in_model, k=1, distance_upper_bound=config.verify_threshold * diameter)
    agreement_3d = float(np.mean(np.isfinite(distance)))
    uv, z, index = _facing_pixels(pose, inputs, obs, mask.shape)
    if not len(uv):
        return 0.0
    colors = _verified_surface(inputs).colors[index]
    in_mask = mask[uv[:, 1], uv[:, 0]]
    depth = obs.depth[uv[:, 1], uv[:, 0]]
    depth_tolerance = 2 * config.verify_threshold * diameter  # the seen surface, and free space
    seen = in_mask & (np.abs(depth - z) < depth_tolerance)
    if not seen.any():
        return 0.0
    observed_colors = obs.rgb[uv[seen, 1], uv[seen, 0]].astype(np.float64) / 255.0
    similarity = np.exp(-np.sum((colors[seen] - observed_colors) ** 2, axis=1) / (2 * config.color_sigma**2))
    agreement_rgb = float(similarity.mean()) * float(in_mask.mean())
    violation, _ = in_front(depth, z, depth_tolerance)
    return agreement_3d * (0.5 + 0.5 * agreement_rgb) * (1.0 - violation)


def best_symmetry_turn(
    pose: np.ndarray, score: float, turns: np.ndarray, score_of: Callable[[np.ndarray], float]
) -> tuple[np.ndarray, float]:
    """The pose turned by the symmetry transform (`turns`, identity first, in the model's frame) that
    `score_of` scores highest, and its score; the pose itself unless a turn scores above it. The shape
    looks the same under every turn: what tells them apart is the colour term of `verify`."""
    best, best_score = pose, score
    for turn in turns[1:]:
        candidate = pose @ turn
        candidate_score = score_of(candidate)
        if candidate_score > best_score:
            best, best_score = candidate, candidate_score
    return best, best_score


def principal_flips(points: np.ndarray) -> np.ndarray:
    """(3, 4, 4) turns by 180 deg about the principal axes of `points` (model frame), through their
    centroid: end for end, upside down and over, the flips a near-symmetric can or box hides."""
    from binpick.objects.symmetry import rotation_about

    centre = points.mean(axis=0)
    _, _, axes = np.linalg.svd(points - centre, full_matrices=False)
    return np.stack([rotation_about(axis, np.pi, centre) for axis in axes])


def onto_visible_surface(
    pose: np.ndarray, inputs: MatchUInputs, obs, config: PoseConfig
) -> np.ndarray | None:
    """The pose moved back along the camera ray through its origin by the median depth its visible
    surface lies in front of what the camera saw (None when it violates no free space): a flat part
    matched on the far side of its visible face comes back onto it."""
    violation, ahead = free_space_violation(pose, inputs, obs, config)
    if violation < config.max_free_space_violation:
        return None
    moved = pose.copy()
    ray = pose[:3, 3] / max(float(np.linalg.norm(pose[:3, 3])), 1e-9)
    moved[:3, 3] += ray * ahead / max(float(ray[2]), 1e-3)  # `ahead` is a depth (along the camera z)
    return moved


def _inlier_scores(
    poses: np.ndarray, source: np.ndarray, target: np.ndarray, weights: np.ndarray, threshold: float
) -> tuple[np.ndarray, np.ndarray]:
    """(weighted inlier score per pose, inlier masks) of `poses` (K, 4, 4), in chunks of bounded memory."""
    scores, masks = [], []
    chunk = max(1, 2_000_000 // max(len(source), 1))
    for first in range(0, len(poses), chunk):
        part = poses[first : first + chunk]
        moved = np.einsum("kij,nj->kni", part[:, :3, :3], source) + part[:, None, :3, 3]
        inliers = np.linalg.norm(moved - target[None], axis=-1) < threshold
        scores.append((inliers * weights[None]).sum(-1))
        masks.append(inliers)
    return np.concatenate(scores), np.concatenate(masks)


def distinct_hypotheses(
    model_pts: np.ndarray,
    scene_pts: np.ndarray,
    weights: np.ndarray,
    diameter: float,
    config: PoseConfig,
    rng: np.random.Generator,
) -> list[np.ndarray]:
    """Up to `config.hypotheses` distinct poses: Kabsch fits of hypotheses x ransac_iterations weighted
    minimal samples over all the matches, ranked by weighted inliers, kept greedily when no kept pose
    is within both `distinct_rotation_deg` and `distinct_translation` x diameter of them (non-maximum
    suppression in pose space), each refit on its inliers."""
    if len(model_pts) < 3:
        return [np.eye(4)]
    threshold = config.inlier_threshold * diameter
    samples = weighted_triplets(weights, config.hypotheses * config.ransac_iterations, rng)
    poses = kabsch(model_pts[samples], scene_pts[samples])
    scores, inliers = _inlier_scores(poses, model_pts, scene_pts, weights, threshold)
    order = np.argsort(-scores, kind="stable")
    kept = _distinct(poses[order], config, diameter, config.hypotheses)
    refit = []
    for index in order[kept]:
        mask = inliers[index]
        refit.append(
            kabsch(model_pts[mask], scene_pts[mask], weights[mask]) if mask.sum() >= 3 else poses[index]
        )
    # two samples of one pose may meet once refit on their inliers: keep the first
    return [refit[k] for k in _distinct(np.array(refit), config, diameter, len(refit))]


def _distinct(poses: np.ndarray, config: PoseConfig, diameter: float, limit: int) -> list[int]:
    """Indices of `poses` (best first), greedily, skipping any within both the rotation and the
    translation limit of one already kept; at most `limit`."""
    cos_limit = np.cos(np.radians(config.distinct_rotation_deg))
    kept: list[int] = []
    for index in range(len(poses)):
        if len(kept) == limit:
            break
        if kept:
            others = poses[kept]
            # cos of the relative rotation angle: (trace(R_a^T R_b) - 1) / 2
            cos_angle = (np.einsum("kij,ij->k", others[:, :3, :3], poses[index, :3, :3]) - 1) / 2
            offset = np.linalg.norm(others[:, :3, 3] - poses[index, :3, 3], axis=1)
            if np.any((offset < config.distinct_translation * diameter) & (cos_angle > cos_limit)):
                continue
        kept.append(index)
    return kept


def hypotheses(
    model_pts: np.ndarray,
    scene_pts: np.ndarray,
    weights: np.ndarray,
    diameter: float,
    config: PoseConfig,
    rng: np.random.Generator,
) -> list[np.ndarray]:
    """`config.hypotheses` poses, each RANSAC on a random half of the correspondences (all for one), or
    with `config.sampling == "distinct"` the distinct best of all minimal samples (`distinct_hypotheses`)."""
    if config.sampling == "distinct":
        return distinct_hypotheses(model_pts, scene_pts, weights, diameter, config, rng)
    poses = []
    for h in range(config.hypotheses):
        if config.hypotheses == 1 or len(model_pts) < 12:
            subset = np.arange(len(model_pts))
        else:
            subset = rng.choice(len(model_pts), size=max(6, len(model_pts) // 2), replace=False)
        pose, _ = ransac(
            model_pts[subset],
            scene_pts[subset],
            weights[subset],
            config.inlier_threshold * diameter,
            config.ransac_iterations,
            rng,
        )
        poses.append(pose)
        del h
    return poses
