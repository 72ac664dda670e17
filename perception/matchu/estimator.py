"""The `matchu`, `matchu-fast` and `matchu-accurate` estimators."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import torch
from scipy.spatial import cKDTree

from binpick.perception.baselines.common import refine_icp
from binpick.perception.matchu.batch import collate, collate_cloud
from binpick.perception.matchu.checkpoint import load_weights
from binpick.perception.matchu.inputs import (
    CloudInputs,
    MatchUInputs,
    cloud_inputs,
    model_cloud,
    prepare_inputs,
)
from binpick.perception.matchu.pose import (
    PoseConfig,
    best_symmetry_turn,
    correspondences,
    hypotheses,
    onto_visible_surface,
    principal_flips,
    verify,
)
from binpick.perception.pointcloud import Cloud, evenly_spaced
from binpick.perception.types import PoseEstimate, Target, target_seed
from binpick.sim.observation import Observation

PRESETS = {
    # 20 hypotheses, ICP, the symmetry turns and the principal-axis flips on 2,048 observed points,
    # verified and refined against 4,096 visible-surface samples (each part's effect: the ablation on
    # docs/matchu.md, generated from scripts/results/bench_estimators_pooled-ablation.json).
    "matchu": PoseConfig(
        hypotheses=20,
        icp=True,
        symmetry_turns=True,
        principal_flips=True,
        max_observed_points=2048,
        surface_points=4096,
    ),
    # Five short RANSACs, ICP and the symmetry turns on 512 of the observed points, verified against
    # 2,048 visible-surface samples, in about FPFH's time per part.
    "matchu-fast": PoseConfig(
        hypotheses=5,
        ransac_iterations=100,
        icp=True,
        symmetry_turns=True,
        max_observed_points=512,
        surface_points=2048,
    ),
    "matchu-accurate": PoseConfig(
        hypotheses=64, icp=True, symmetry_turns=True, principal_flips=True, surface_points=8192
    ),
}


@dataclass(frozen=True)
class PreparedModel:
    """A CAD model as MatchU sees it: its resampled cloud P, the network's encoding of P, and the turns
    its pose is tried under (principal-axis flips; the shape's own symmetries, identity first)."""

    inputs: CloudInputs
    encoding: dict[str, torch.Tensor]
    flips: np.ndarray  # (3, 4, 4)
    turns: np.ndarray  # (K, 4, 4); the identity alone without symmetry turns
    surface: Cloud | None  # visible-surface samples for verification and ICP (`surface_points`)
    surface_tree: cKDTree | None  # of all the visible-surface samples, for verification's 3D term


class MatchUEstimator:
    """MatchU: network correspondences, hypotheses by RANSAC, 3D + RGB + free-space verification against
    dense samples of the model's visible surface, optional ICP onto them; a pose whose visible surface
    floats in front of what the camera saw is also tried moved back onto it, turned end for end about
    its principal axes (`matchu`, `matchu-accurate`) and by each of the shape's own symmetries, where
    only the colours tell the turns apart. The CAD model's cloud, its encoding by the network and its
    visible-surface samples are computed once per model.

    Options override the preset: hypotheses, icp, kappa, ransac_iterations, symmetry_turns,
    symmetry_steps, principal_flips, max_observed_points, surface_points (0: verify against the network's
    model points), checkpoint (path), seed.
    The RGB ablation is a checkpoint trained without RGB (`NetworkConfig(rgb=False)`), not an option.
    """

    def __init__(
        self,
        preset: str = "matchu",
        checkpoint: str | None = None,
        seed: int = 0,
        **overrides: object,
    ) -> None:
        self.pose_config = replace(PRESETS[preset], **overrides)  # type: ignore[arg-type]
        self.net, self.input_config, self.meta = load_weights(checkpoint)
        self.seed = int(seed)
        suffix = "" if self.net.config.rgb else "-no-rgb"
        custom = (
            "" if not overrides else "(" + ",".join(f"{k}={v}" for k, v in sorted(overrides.items())) + ")"
        )
        self.name = f"{preset}{suffix}{custom}"
        self._models: dict[tuple[str, str], PreparedModel] = {}

    @classmethod
    def from_network(cls, net, input_config, preset: str = "matchu-fast", seed: int = 0) -> MatchUEstimator:
        """An estimator around an in-memory network (used for validation during training)."""
        estimator = cls.__new__(cls)
        estimator.pose_config = PRESETS[preset]
        estimator.net, estimator.input_config, estimator.meta = net, input_config, {}
        estimator.seed, estimator.name = seed, preset
        estimator._models = {}
        return estimator

    def _prepared_model(self, target: Target) -> PreparedModel:
        """The CAD cloud P, the network's encoding of it and the model's turns, computed once per model
        (a robot knows its parts before it sees them) and reused for every observation."""
        # Geometry and texture: ketchup, green_ketchup and blue_ketchup share a mesh, not their colours.
        model = target.model
        key = (model.mesh_hash, model.name)
        if key not in self._models:
            rng = np.random.default_rng([self.seed, 7])
            inputs = cloud_inputs(
                model_cloud(model, self.input_config.n_points * 2, rng), self.input_config, rng
            )
            with torch.no_grad():
                encoding = self.net.encode_model(collate_cloud(inputs, model.diameter))
            turns = np.eye(4)[None]
            if self.pose_config.symmetry_turns:
                from binpick.objects.symmetry import geometric_symmetry_transforms

                turns = geometric_symmetry_transforms(
                    model.vertices, model.faces, model.mesh_hash, self.pose_config.symmetry_steps
                )
            surface, surface_tree = None, None
            if self.pose_config.surface_points:
                dense = model.visible_surface
                n = self.pose_config.surface_points
                surface = Cloud(dense.points[:n], dense.normals[:n], dense.colors[:n])
                surface_tree = cKDTree(dense.points)
            self._models[key] = PreparedModel(
                inputs, encoding, principal_flips(inputs.points), turns, surface, surface_tree
            )
        return self._models[key]

    def estimate(self, obs: Observation, target: Target) -> PoseEstimate | None:
        start = time.perf_counter()
        prepared_inputs = self.prepare(obs, target)
        if prepared_inputs is None:
            return None
        inputs, prepared, rng = prepared_inputs
        poses = self.propose(obs, target, inputs, prepared, rng)
        if not poses:
            return None
        return self.choose(poses, inputs, prepared, obs, target, start)

    def prepare(
        self, obs: Observation, target: Target
    ) -> tuple[MatchUInputs, PreparedModel, np.random.Generator] | None:
        """The network's inputs for one target (None without usable depth in its mask), the prepared
        model and the target's random generator."""
        rng = np.random.default_rng([self.seed, target_seed(target)])
        prepared = self._prepared_model(target)
        inputs = prepare_inputs(
            obs, target.mask, target.model, self.input_config, rng, model_inputs=prepared.inputs
        )
        if inputs is None:
            return None
        inputs.scene_full = evenly_spaced(inputs.scene_full, self.pose_config.max_observed_points)
        inputs.surface, inputs.surface_tree = prepared.surface, prepared.surface_tree
        return inputs, prepared, rng

    def matches(
        self, inputs: MatchUInputs, prepared: PreparedModel
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The network's fine correspondences: model points, observed points (camera frame), weights."""
        with torch.no_grad():
            batch = collate([inputs])
            outputs = self.net(batch, prepared.encoding)
            model_idx, scene_idx, weights = correspondences(
                outputs,
                batch,
                self.net.dustbin,
                self.pose_config.kappa,
                self.input_config.k_fine,
                self.pose_config.min_confidence,
                self.pose_config.matching_temperature,
            )
        return inputs.model.points[model_idx], inputs.scene.points[scene_idx], np.asarray(weights)

    def propose(
        self,
        obs: Observation,
        target: Target,
        inputs: MatchUInputs,
        prepared: PreparedModel,
        rng: np.random.Generator,
    ) -> list[np.ndarray]:
        """The pose hypotheses: the network's correspondences, then RANSAC (`pose.hypotheses`)."""
        model_pts, scene_pts, weights = self.matches(inputs, prepared)
        if len(model_pts) < 3:
            return []
        return hypotheses(model_pts, scene_pts, weights, inputs.diameter, self.pose_config, rng)

    def choose(
        self,
        poses: list[np.ndarray],
        inputs: MatchUInputs,
        prepared: PreparedModel,
        obs: Observation,
        target: Target,
        start: float,
    ) -> PoseEstimate:
        """MatchU's pose step on any hypotheses: verification, ICP, the free-space move, the flips and
        the symmetry turns; the best verified pose."""
        if len(poses) == 1:
            scored = [(poses[0], verify(poses[0], inputs, obs, target.mask, self.pose_config))]
        else:
            scored = sorted(
                ((p, verify(p, inputs, obs, target.mask, self.pose_config)) for p in poses),
                key=lambda h: -h[1],
            )
        best, score = scored[0]
        model_cloud_ = prepared.surface
        if model_cloud_ is None:
            model_cloud_ = Cloud(inputs.model.points, inputs.model.normals)

        def refined(pose: np.ndarray) -> np.ndarray:
            if not self.pose_config.icp:
                return pose
            return refine_icp(model_cloud_, inputs.scene_full, pose, inputs.diameter * 0.05)[0]

        if self.pose_config.icp:
            candidate = refined(best)
            candidate_score = verify(candidate, inputs, obs, target.mask, self.pose_config)
            if candidate_score >= score:
                best, score = candidate, candidate_score
        # A flat part matched on the far side of its own visible face floats one thickness in front of
        # it: the camera saw through it. Moved back onto what the camera saw (and refined), it may score.
        moved = onto_visible_surface(best, inputs, obs, self.pose_config)
        if moved is not None:
            candidate = refined(moved)
            candidate_score = verify(candidate, inputs, obs, target.mask, self.pose_config)
            if candidate_score > score:
                best, score = candidate, candidate_score

        def score_of(pose: np.ndarray) -> float:
            return verify(pose, inputs, obs, target.mask, self.pose_config)

        options = [(best, score)]
        if self.pose_config.principal_flips:
            # A can or a box nearly the same at both ends: its flip is no symmetry of the mesh, so no turn
            # proposes it. Turned end for end about each principal axis and refined, the best of the three
            # competes with the pose (after the symmetry turns: a flipped can's label may need one too).
            flipped = (refined(best @ flip) for flip in prepared.flips)
            options.append(max(((c, score_of(c)) for c in flipped), key=lambda option: option[1]))
        if self.pose_config.symmetry_turns:
            options = [best_symmetry_turn(pose, s, prepared.turns, score_of) for pose, s in options]
        best, score = max(options, key=lambda option: option[1])  # the first on a tie: unflipped
        return PoseEstimate(
            T_cam_obj=best, score=float(score), runtime=time.perf_counter() - start, hypotheses=scored
        )


class PPFVerifiedEstimator(MatchUEstimator):
    """The fair baseline for MatchU's network: PPF's clustered hypotheses (Drost voting, no ICP of its
    own) put through MatchU's pose step, so that a comparison with `matchu` measures the network's
    hypotheses alone. Options: candidates (PPF's clusters kept, default 5), the PPF options
    voxel_fraction, angle_bins, reference_fraction, alpha_bins, and MatchU's pose-step options."""

    def __init__(
        self,
        preset: str = "matchu",
        checkpoint: str | None = None,
        seed: int = 0,
        candidates: int = 5,
        ppf: dict | None = None,
        **overrides: object,
    ) -> None:
        from binpick.perception.baselines.ppf import PPFEstimator

        super().__init__(preset=preset, checkpoint=checkpoint, seed=seed, **overrides)
        self.ppf = PPFEstimator(icp=False, candidates=candidates, seed=seed, **(ppf or {}))
        self.name = "ppf-verified" + self.name[len(preset) :]

    def propose(
        self,
        obs: Observation,
        target: Target,
        inputs: MatchUInputs,
        prepared: PreparedModel,
        rng: np.random.Generator,
    ) -> list[np.ndarray]:
        """PPF's hypotheses, best voted first."""
        estimate = self.ppf.estimate(obs, target)
        return [] if estimate is None else [pose for pose, _ in estimate.hypotheses]
