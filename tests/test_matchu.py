"""MatchU network properties: rotation invariance, shapes, Sinkhorn marginals, losses that learn."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from binpick.perception.matchu.batch import collate
from binpick.perception.matchu.inputs import InputConfig, cloud_inputs, crop_around_mask
from binpick.perception.matchu.losses import LossConfig, matchu_loss
from binpick.perception.matchu.network import MatchUNet, NetworkConfig
from binpick.perception.matchu.sinkhorn import log_sinkhorn_dustbin
from binpick.perception.pointcloud import Cloud

SMALL = InputConfig(n_points=256, n_superpoints=32, k_point=8, k_patch=16, k_fine=8, crop_size=64)


def _object_cloud(rng: np.random.Generator, n: int = 600) -> Cloud:
    from binpick.objects.procedural import procedural_object

    model = procedural_object(2)
    sample = model.sample_surface(n, rng)
    return Cloud(sample.points, sample.normals, sample.colors)


def _inputs(seed: int = 0, pose: np.ndarray | None = None):
    from binpick.perception.matchu.inputs import MatchUInputs

    rng = np.random.default_rng(seed)
    model = _object_cloud(rng)
    pose = np.eye(4) if pose is None else pose
    seen = model.select(np.nonzero(model.normals @ [0, 0, -1.0] > -0.2)[0])  # roughly one side
    scene = Cloud(seen.points @ pose[:3, :3].T + pose[:3, 3], seen.normals @ pose[:3, :3].T, seen.colors)
    crop = np.zeros((SMALL.crop_size, SMALL.crop_size, 4), np.uint8)
    crop[16:48, 16:48] = 200
    K = np.array([[300.0, 0, 32], [0, 300.0, 32], [0, 0, 1]])
    return MatchUInputs(
        cloud_inputs(model, SMALL, rng), cloud_inputs(scene, SMALL, rng), crop, K, 0.12, scene
    ), pose


def _rigid(inputs, transform):
    from dataclasses import replace

    def move(cloud, t):
        return replace(
            cloud, points=cloud.points @ t[:3, :3].T + t[:3, 3], normals=cloud.normals @ t[:3, :3].T
        )

    return replace(inputs, model=move(inputs.model, transform[0]), scene=move(inputs.scene, transform[1]))


def _random_pose(rng: np.random.Generator) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    pose[:3, 3] = rng.normal(size=3)
    return pose


@pytest.fixture(scope="module")
def net() -> MatchUNet:
    torch.manual_seed(0)
    return MatchUNet(NetworkConfig(d_point=32, d_model=64, d_fine=32, heads=4)).double().eval()


def _double(items: list) -> dict:
    return collate(items, dtype=torch.float64)


def test_output_shapes(net):
    inputs, _ = _inputs()
    with torch.no_grad():
        out = net(_double([inputs, inputs]))
    assert out["p_coarse"].shape == (2, 32, 64) and out["q_coarse"].shape == (2, 32, 64)
    assert out["p_fine"].shape == (2, 256, 32) and out["q_fine"].shape == (2, 256, 32)
    assert out["pixels"].shape == (2, (64 // 8) ** 2, 64)
    np.testing.assert_allclose(out["p_coarse"].norm(dim=-1).numpy(), 1, atol=1e-9)


def test_descriptors_are_invariant_to_rigid_motions(net):
    inputs, _ = _inputs()
    rng = np.random.default_rng(3)
    moved = _rigid(inputs, (_random_pose(rng), _random_pose(rng)))
    with torch.no_grad():
        a = net(_double([inputs]))
        b = net(_double([moved]))
    for key in ("p_coarse", "q_coarse", "p_fine", "q_fine", "pixels"):
        change = (a[key] - b[key]).norm() / a[key].norm()
        assert change < 1e-4, (key, float(change))


def test_principal_flips_turn_a_tapered_can_end_for_end_about_its_centre():
    """The flips are proper half turns about the centroid, and one of them swaps a tapered can's wide
    and narrow ends (what no symmetry of its mesh does) while keeping its axis."""
    from binpick.objects.procedural import NEAR_SYMMETRIC_BASE, procedural_object
    from binpick.perception.matchu.pose import principal_flips

    can = next(
        m
        for m in (procedural_object(NEAR_SYMMETRIC_BASE + i) for i in range(20))
        if m.metadata["kind"] == "tapered_cylinder"
    )
    points = can.sample_surface(3000, np.random.default_rng(0)).points
    flips = principal_flips(points)
    centre = points.mean(axis=0)
    for flip in flips:
        rotation = flip[:3, :3]
        np.testing.assert_allclose(rotation @ rotation, np.eye(3), atol=1e-9)
        assert np.linalg.det(rotation) == pytest.approx(1.0)
        np.testing.assert_allclose(flip[:3, :3] @ centre + flip[:3, 3], centre, atol=1e-9)
    end_for_end = [f for f in flips if f[2, 2] < -0.99]  # the can's axis is the model's z
    assert len(end_for_end) == 2


@pytest.mark.parametrize("fusion", ["lft", "v1"])
def test_a_model_encoded_once_gives_the_same_descriptors_for_every_observation(fusion):
    """The estimator encodes each CAD model once and reuses it: the descriptors must be those of the
    full forward pass, for another observation of the same model too."""
    torch.manual_seed(0)
    small = MatchUNet(NetworkConfig(d_point=32, d_model=64, d_fine=32, heads=4, fusion=fusion)).double()
    small.eval()
    inputs, _ = _inputs()
    rng = np.random.default_rng(5)
    other = _rigid(inputs, (np.eye(4), _random_pose(rng)))
    with torch.no_grad():
        encoding = small.encode_model(_double([inputs])["model"])
        for observation in (inputs, other):
            batch = _double([observation])
            full, cached = small(batch), small(batch, encoding)
            for key in full:
                torch.testing.assert_close(cached[key], full[key], rtol=0, atol=1e-12)


def test_sinkhorn_marginals():
    scores = torch.randn(3, 5, 7, dtype=torch.float64)
    assign = log_sinkhorn_dustbin(scores, torch.tensor(0.5), iterations=200).exp()
    np.testing.assert_allclose(assign[:, :5, :].sum(-1).numpy(), 1, atol=1e-6)  # each real row: mass 1
    np.testing.assert_allclose(assign[:, :, :7].sum(-2).numpy(), 1, atol=1e-6)  # each real column: mass 1
    np.testing.assert_allclose(assign[:, 5, :].sum(-1).numpy(), 7, atol=1e-5)  # dustbin row absorbs N
    np.testing.assert_allclose(assign[:, :, 7].sum(-1).numpy(), 5, atol=1e-5)  # dustbin column absorbs M


def test_losses_are_finite_and_decrease_on_a_tiny_batch():
    torch.manual_seed(0)
    model = MatchUNet(NetworkConfig(d_point=32, d_model=64, d_fine=32, heads=4))
    rng = np.random.default_rng(5)
    poses = [_random_pose(rng) for _ in range(2)]
    for pose in poses:
        pose[:3, 3] = [0.0, 0.0, 0.6]
    items = [_inputs(seed=s, pose=pose) for s, pose in enumerate(poses)]
    batch = collate([i for i, _ in items], [p for _, p in items])
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
    config = LossConfig(overlap_radius=0.06, fine_pairs=8)
    history = []
    for _ in range(15):
        losses = matchu_loss(model(batch), batch, config, SMALL.k_fine, model.dustbin)
        assert all(torch.isfinite(v) for v in losses.values())
        optimiser.zero_grad()
        losses["loss"].backward()
        optimiser.step()
        history.append(float(losses["loss"].detach()))
    assert history[-1] < 0.7 * history[0]


def test_crop_intrinsics_map_pixels_into_the_crop():
    rgb = np.zeros((480, 640, 3), np.uint8)
    mask = np.zeros((480, 640), bool)
    mask[100:200, 300:350] = True
    K = np.array([[615.0, 0, 319.5], [0, 615.0, 239.5], [0, 0, 1]])
    crop, crop_K = crop_around_mask(rgb, mask, K, size=128)
    point = np.array([0.0, 0.0, 1.0])  # projects to (319.5, 239.5) in the image: outside this crop
    pixel = (K @ point)[:2] / point[2]
    crop_pixel = (crop_K @ point)[:2] / point[2]
    scale = crop_K[0, 0] / K[0, 0]
    centre = np.array([324.5, 149.5])  # mask box centre
    np.testing.assert_allclose(crop_pixel, (pixel - centre) * scale + 64, atol=1e-9)
    assert crop[..., 3].max() == 255 and crop.shape == (128, 128, 4)


def test_texture_variants_of_one_mesh_keep_their_own_colours(binpick_scene):
    """ketchup-shaped objects share a mesh but not a texture: the estimate of one must not depend on
    whether a sibling was estimated first (its coloured model cloud was reused once)."""
    from binpick.perception import create
    from binpick.perception.types import Target

    scene = binpick_scene(seed=2, objects=2, object_names=("green_ketchup", "blue_ketchup"), depth_noise=None)
    obs = scene.capture()
    green, blue = (Target(obs.mask == i, scene.object_models[i - 1]) for i in (1, 2))
    fresh = create("matchu-fast").estimate(obs, blue)
    primed = create("matchu-fast")
    primed.estimate(obs, green)
    again = primed.estimate(obs, blue)
    assert fresh is not None and again is not None
    np.testing.assert_allclose(again.T_cam_obj, fresh.T_cam_obj, atol=1e-9)


def test_the_geometry_only_network_has_no_image_branch_and_trains():
    """The honest RGB ablation is a network without RGB input: no 2D encoder, no superpixels, no
    bridged loss; its 3D branch never sees colour either."""
    torch.manual_seed(0)
    config = NetworkConfig(d_point=32, d_model=64, d_fine=32, heads=4, rgb=False)
    model = MatchUNet(config)
    assert not any(name.startswith(("image_encoder", "pixels_from")) for name, _ in model.named_parameters())
    rng = np.random.default_rng(5)
    pose = _random_pose(rng)
    pose[:3, 3] = [0.0, 0.0, 0.6]
    item, _ = _inputs(seed=1, pose=pose)
    batch = collate([item], [pose])
    outputs = model(batch)
    assert "pixels" not in outputs
    batch["crop"] = torch.rand_like(batch["crop"])  # the image cannot change anything
    batch["model"]["colors"] = torch.rand_like(batch["model"]["colors"])
    again = model(batch)
    torch.testing.assert_close(outputs["p_coarse"], again["p_coarse"])
    losses = matchu_loss(
        outputs, batch, LossConfig(overlap_radius=0.06, fine_pairs=8), SMALL.k_fine, model.dustbin
    )
    assert torch.isfinite(losses["loss"]) and float(losses["bridge"]) == 0.0
    losses["loss"].backward()


def test_the_loss_uses_the_papers_weights():
    from binpick.perception.matchu.losses import LossConfig

    config = LossConfig()
    coarse_share = config.lambda_coarse * config.lambda_bridge  # L_P'Q'
    bridge_share = config.lambda_coarse * (1 - config.lambda_bridge)  # each of L_K'Q', L_K'P'
    assert (coarse_share, bridge_share, 1 - config.lambda_coarse) == pytest.approx((0.15, 0.35, 0.5))


def test_patch_overlap_is_one_for_a_cloud_against_itself_and_zero_far_away():
    from binpick.perception.matchu.losses import patch_overlap

    item, _ = _inputs(seed=2, pose=np.eye(4))
    same = collate([item], [np.eye(4)])
    same["scene"] = same["model"]
    overlap = patch_overlap(same, radius=1e-3)  # cdist is exact to ~1e-4 only (matrix form)
    torch.testing.assert_close(torch.diagonal(overlap[0]), torch.ones(overlap.shape[1]))
    far = np.eye(4)
    far[:3, 3] = [5.0, 0.0, 0.0]  # 5 diameters away: nothing corresponds
    same["T"] = collate([item], [far])["T"]
    assert float(patch_overlap(same, radius=0.04).max()) == 0.0


@pytest.mark.parametrize(
    "name, fusion, colours_in_3d, rgb",
    [
        ("matchu.pt", "v1", True, True),
        ("matchu_lft.pt", "lft", False, True),
        ("matchu_norgb.pt", "lft", False, False),
    ],
)
def test_the_shipped_weights_load_as_the_network_they_were_trained_as(name, fusion, colours_in_3d, rgb):
    """The shipped checkpoints (the paper's LFT design, the default; the first design, v1; the LFT
    network's RGB ablation, trained without RGB) load with their own network config and say in their
    meta how they were trained (training-split objects only)."""
    from pathlib import Path

    from binpick.perception.matchu.checkpoint import load_weights

    path = Path(__file__).resolve().parents[1] / "perception" / "matchu" / "checkpoints" / name
    net, _, meta = load_weights(str(path))
    assert net.config.fusion == fusion and net.config.colors_in_3d is colours_in_3d
    assert net.config.rgb is rgb
    if fusion == "lft":
        # the RGB candidate was continued past the ablation's 36,000-sample budget (docs/matchu.md)
        assert meta["samples_seen"] == (46000 if rgb else 36000) and meta["seed"] == 1
        assert meta["objects"].startswith("train split only")


def test_the_default_weights_and_presets_are_the_best_validated():
    """`matchu` without options loads the LFT weights and turns its pose by the shape's symmetries;
    `matchu-fast` too, with fewer, shorter RANSACs on fewer observed points; `matchu` also tries the
    principal-axis flips, `matchu-fast` does not (docs/matchu.md: validation figures of each choice)."""
    from binpick.perception.matchu.checkpoint import SHIPPED_CHECKPOINT, load_weights
    from binpick.perception.matchu.estimator import PRESETS

    net, _, meta = load_weights()
    assert SHIPPED_CHECKPOINT.name == "matchu_lft.pt"
    assert net.config.fusion == "lft" and not net.config.colors_in_3d and net.config.rgb
    assert meta["samples_seen"] == 46000
    assert PRESETS["matchu"].symmetry_turns and PRESETS["matchu-fast"].symmetry_turns
    fast, full = PRESETS["matchu-fast"], PRESETS["matchu"]
    assert fast.icp and fast.hypotheses < full.hypotheses and fast.max_observed_points == 512
    assert full.principal_flips and not fast.principal_flips and full.max_observed_points == 2048


def test_a_pose_floating_in_front_of_the_seen_surface_is_caught_and_moved_back_onto_it():
    """A flat part matched on the far side of its own visible face (its bottom on the observed top) has
    the same points, one thickness nearer the camera: the camera would have seen it there. Verification
    finds the free space it violates, and the pose moved back along the ray lies on what was seen."""
    from types import SimpleNamespace

    import trimesh

    from binpick.perception.matchu.pose import PoseConfig, free_space_violation, onto_visible_surface

    plate = trimesh.creation.box((0.10, 0.08, 0.02))
    points, faces = trimesh.sample.sample_surface_even(plate, 3000, seed=0)
    inputs = SimpleNamespace(
        model=SimpleNamespace(points=np.asarray(points), normals=plate.face_normals[faces]),
        diameter=float(np.linalg.norm(plate.extents)),
        surface=None,
    )
    # the camera looks down +z at the plate's top face (its -z face, 0.59 m away), the table 0.61 m away
    K = np.array([[600.0, 0, 160], [0, 600.0, 120], [0, 0, 1]])
    truth = np.eye(4)
    truth[:3, 3] = [0.0, 0.0, 0.60]
    v, u = np.mgrid[0:240, 0:320]
    x, y = (u - 160) / 600.0, (v - 120) / 600.0
    on_plate = (np.abs(x * 0.59) <= 0.05) & (np.abs(y * 0.59) <= 0.04)
    obs = SimpleNamespace(K=K, depth=np.where(on_plate, 0.59, 0.61))
    config = PoseConfig()
    assert free_space_violation(truth, inputs, obs, config)[0] < 0.05
    assert onto_visible_surface(truth, inputs, obs, config) is None
    floating = truth.copy()
    floating[2, 3] -= 0.02  # bottom face on the seen top: the whole visible face 20 mm in front of it
    violation, ahead = free_space_violation(floating, inputs, obs, config)
    assert violation > 0.9 and ahead == pytest.approx(0.02, abs=0.002)
    back = onto_visible_surface(floating, inputs, obs, config)
    assert np.linalg.norm(back[:3, 3] - truth[:3, 3]) < 0.002


def test_ransac_triplets_are_distinct_and_drawn_as_sequential_sampling_by_weight():
    """RANSAC's minimal samples: 3 distinct correspondences each, drawn one after another in proportion
    to the weights of those left. With weights 1, 2, 3, 4 the chance that index 0 is among the three is
    exactly 1 - P(it is the one left out), computed here by enumerating the draws."""
    from itertools import permutations

    from binpick.perception.matchu.pose import weighted_triplets

    weights = np.array([1.0, 2.0, 3.0, 4.0])
    samples = weighted_triplets(weights, 200_000, np.random.default_rng(0))
    assert samples.shape == (200_000, 3)
    assert np.all(np.sort(samples, axis=1)[:, 1:] != np.sort(samples, axis=1)[:, :-1])
    included = np.zeros(4)
    for order in permutations(range(4), 3):
        p, left = 1.0, weights.sum()
        for i in order:
            p, left = p * weights[i] / left, left - weights[i]
        included[list(order)] += p
    measured = np.bincount(samples.ravel(), minlength=4) / len(samples)
    np.testing.assert_allclose(measured, included, atol=0.004)
    # a zero weight is never drawn while three others can be
    assert 0 not in weighted_triplets(np.array([0.0, 1, 1, 1, 1]), 1000, np.random.default_rng(1))


def test_ransac_recovers_a_pose_through_outliers():
    """60 % of the correspondences right (1 mm noise), 40 % random: RANSAC finds the pose within 2 mm."""
    from binpick.perception.matchu.pose import ransac

    rng = np.random.default_rng(3)
    model = rng.uniform(-0.05, 0.05, (300, 3))
    truth = np.eye(4)
    truth[:3, :3] = Rotation.from_euler("xyz", [20, -35, 70], degrees=True).as_matrix()
    truth[:3, 3] = [0.02, -0.01, 0.5]
    scene = model @ truth[:3, :3].T + truth[:3, 3] + rng.normal(0, 0.001, model.shape)
    scene[180:] = rng.uniform(-0.05, 0.05, (120, 3)) + truth[:3, 3]
    pose, inliers = ransac(model, scene, np.ones(300), 0.005, 200, rng)
    assert inliers >= 170
    assert np.linalg.norm(pose[:3, 3] - truth[:3, 3]) < 0.002
    assert np.degrees(Rotation.from_matrix(pose[:3, :3] @ truth[:3, :3].T).magnitude()) < 1.0


def test_distinct_hypotheses_keep_a_second_pose_that_halves_lose():
    """60 % of the matches agree with one pose and 40 % with another (the two ends of a near-symmetric
    part): the distinct sampling returns both among its hypotheses, pairwise distinct; today's
    halves find the first pose every time."""
    from dataclasses import replace

    from binpick.perception.matchu.pose import PoseConfig, hypotheses

    rng = np.random.default_rng(5)
    model = rng.uniform(-0.05, 0.05, (300, 3))
    first, second = np.eye(4), np.eye(4)
    first[:3, 3] = second[:3, 3] = [0.0, 0.0, 0.5]
    second[:3, :3] = Rotation.from_euler("z", 180, degrees=True).as_matrix()
    scene = model @ first[:3, :3].T + first[:3, 3]
    scene[180:] = model[180:] @ second[:3, :3].T + second[:3, 3]
    scene += rng.normal(0, 0.0005, scene.shape)

    def found(poses, pose):
        return any(
            np.degrees(Rotation.from_matrix(p[:3, :3] @ pose[:3, :3].T).magnitude()) < 2 for p in poses
        )

    config = PoseConfig(hypotheses=5, ransac_iterations=100, inlier_threshold=0.05)
    halves = hypotheses(model, scene, np.ones(300), 0.1, config, np.random.default_rng(0))
    assert found(halves, first) and not found(halves, second)
    distinct = hypotheses(model, scene, np.ones(300), 0.1, replace(config, sampling="distinct"), rng)
    assert found(distinct[:2], first) and found(distinct[:2], second)
    for a in range(len(distinct)):
        for b in range(a):
            angle = np.degrees(Rotation.from_matrix(distinct[a][:3, :3] @ distinct[b][:3, :3].T).magnitude())
            offset = np.linalg.norm(distinct[a][:3, 3] - distinct[b][:3, 3])
            assert angle > 15 or offset > 0.01


def test_verification_scores_the_seen_pose_above_one_beside_it():
    """A plate seen from above: its true pose agrees with the observed points (measured in the model's
    frame against one KD-tree) far better than the same pose 3 cm to the side."""
    from types import SimpleNamespace

    import trimesh

    from binpick.perception.matchu.pose import PoseConfig, verify

    plate = trimesh.creation.box((0.10, 0.08, 0.02))
    points, faces = trimesh.sample.sample_surface_even(plate, 3000, seed=0)
    points = np.asarray(points)
    rng = np.random.default_rng(0)
    model = cloud_inputs(
        Cloud(points, plate.face_normals[faces], np.full((len(points), 3), 0.5)),
        InputConfig(n_points=1024),
        rng,
    )
    truth = np.eye(4)
    truth[:3, 3] = [0.0, 0.0, 0.60]  # the camera looks down +z at the plate's -z face, 0.59 m away
    K = np.array([[600.0, 0, 160], [0, 600.0, 120], [0, 0, 1]])
    v, u = np.mgrid[0:240, 0:320]
    x, y = (u - 160) / 600.0, (v - 120) / 600.0
    on_plate = (np.abs(x * 0.59) <= 0.05) & (np.abs(y * 0.59) <= 0.04)
    depth = np.where(on_plate, 0.59, 0.61)
    seen = np.stack([x[on_plate] * 0.59, y[on_plate] * 0.59, np.full(on_plate.sum(), 0.59)], axis=1)
    inputs = SimpleNamespace(
        model=model,
        scene_full=Cloud(seen),
        diameter=float(np.linalg.norm(plate.extents)),
        surface=None,
        surface_tree=None,
    )
    obs = SimpleNamespace(K=K, depth=depth, rgb=np.full((240, 320, 3), 128, np.uint8))
    beside = truth.copy()
    beside[0, 3] += 0.03
    right = verify(truth, inputs, obs, on_plate, PoseConfig())
    assert right > 0.8
    assert verify(beside, inputs, obs, on_plate, PoseConfig()) < 0.8 * right

    # With 256 model points (13 mm apart on the plate) many seen points lie farther than the 3.9 mm
    # threshold from any of them at the right pose; against dense surface samples none do.
    from scipy.spatial import cKDTree

    inputs.model = cloud_inputs(
        Cloud(points, plate.face_normals[faces], np.full((len(points), 3), 0.5)),
        InputConfig(n_points=256, n_superpoints=32),
        rng,
    )
    sparse = verify(truth, inputs, obs, on_plate, PoseConfig())
    inputs.surface = Cloud(points, plate.face_normals[faces], np.full((len(points), 3), 0.5))
    inputs.surface_tree = cKDTree(points)
    dense = verify(truth, inputs, obs, on_plate, PoseConfig())
    assert sparse < 0.8 < dense
    assert verify(beside, inputs, obs, on_plate, PoseConfig()) < 0.8 * dense


def test_a_turn_by_the_shapes_symmetry_puts_the_coloured_face_back_where_it_was_seen():
    """A plate red on one face and blue on the other, seen red side up: turned upside down it has the
    same shape, so the 3D terms cannot tell, but the colours can. Verification scores the seen face
    higher, and the symmetry turn brings a flipped estimate back to it."""
    from types import SimpleNamespace

    import trimesh

    from binpick.objects.symmetry import rotation_about
    from binpick.perception.matchu.pose import PoseConfig, best_symmetry_turn, verify

    plate = trimesh.creation.box((0.10, 0.08, 0.02))
    points, faces = trimesh.sample.sample_surface_even(plate, 3000, seed=0)
    points, normals = np.asarray(points), plate.face_normals[faces]
    red, blue = np.array([0.9, 0.1, 0.1]), np.array([0.1, 0.1, 0.9])
    colors = np.where(normals[:, 2:3] < -0.5, red, np.where(normals[:, 2:3] > 0.5, blue, 0.5))
    model = cloud_inputs(Cloud(points, normals, colors), InputConfig(n_points=1024), np.random.default_rng(0))
    truth = np.eye(4)
    truth[:3, 3] = [0.0, 0.0, 0.60]  # the camera looks down +z at the plate's -z face (red)
    K = np.array([[600.0, 0, 160], [0, 600.0, 120], [0, 0, 1]])
    v, u = np.mgrid[0:240, 0:320]
    x, y = (u - 160) / 600.0, (v - 120) / 600.0
    on_plate = (np.abs(x * 0.59) <= 0.05) & (np.abs(y * 0.59) <= 0.04)
    seen = np.stack([x[on_plate] * 0.59, y[on_plate] * 0.59, np.full(on_plate.sum(), 0.59)], axis=1)
    rgb = np.full((240, 320, 3), 128, np.uint8)
    rgb[on_plate] = (red * 255).astype(np.uint8)
    inputs = SimpleNamespace(
        model=model,
        scene_full=Cloud(seen),
        diameter=float(np.linalg.norm(plate.extents)),
        surface=None,
        surface_tree=None,
    )
    obs = SimpleNamespace(K=K, depth=np.where(on_plate, 0.59, 0.61), rgb=rgb)
    config = PoseConfig()

    def score(pose):
        return verify(pose, inputs, obs, on_plate, config)

    flip = rotation_about([1, 0, 0], np.pi)  # the box's symmetry: the same shape, blue side up
    flipped = truth @ flip
    assert score(truth) > 1.3 * score(flipped)
    turns = np.stack([np.eye(4), flip, rotation_about([0, 1, 0], np.pi), rotation_about([0, 0, 1], np.pi)])
    turned, turned_score = best_symmetry_turn(flipped, score(flipped), turns, score)
    assert turned[:3, 2] @ truth[:3, 2] > 0.99  # red side toward the camera again
    assert turned_score == pytest.approx(score(turned)) and turned_score > score(flipped)
    # a pose already right stays as it is
    kept, _ = best_symmetry_turn(truth, score(truth), turns, score)
    assert kept[:3, 2] @ truth[:3, 2] > 0.99


def test_point_pair_features_of_a_hand_made_pair():
    """Two points 0.03 apart along x, normals at 60 deg to the line and to each other: the distance
    over the radius, then three true cosines."""
    from binpick.perception.matchu.network import point_pair_features

    p_ref = torch.tensor([[[0.0, 0.0, 0.0]]], dtype=torch.float64)
    n_ref = torch.tensor([[[0.5, np.sqrt(3) / 2, 0.0]]], dtype=torch.float64)  # cos(n1, d) = 0.5
    p_nb = torch.tensor([[[[0.03, 0.0, 0.0]]]], dtype=torch.float64)
    n_nb = torch.tensor([[[[-1.0, 0.0, 0.0]]]], dtype=torch.float64)  # cos(n2, d) = -1, cos(n1, n2) = -0.5
    features = point_pair_features(p_ref, n_ref, p_nb, n_nb, radius=0.05)
    np.testing.assert_allclose(features.reshape(4).numpy(), [0.6, 0.5, -1.0, -0.5], atol=1e-12)
    coincident = point_pair_features(p_ref, n_ref, p_ref.unsqueeze(2), n_ref.unsqueeze(2), radius=0.05)
    np.testing.assert_allclose(coincident.reshape(4).numpy(), [0.0, 0.0, 0.0, 1.0], atol=1e-12)


@pytest.mark.parametrize("fusion", ["lft", "v1"])
def test_weights_trained_on_scaled_ppf_cosines_compute_the_same_function_after_adoption(fusion, monkeypatch):
    """A network trained before the cosine fix (angle terms times the radius) gives the same
    descriptors on the fixed features once `adopt_scaled_ppf` rescales its PPF input weights."""
    import binpick.perception.matchu.network as network
    from binpick.perception.matchu.checkpoint import adopt_scaled_ppf

    torch.manual_seed(3)
    config = NetworkConfig(
        d_point=32, d_model=64, d_fine=32, heads=4, fusion=fusion, colors_in_3d=fusion == "v1"
    )
    net = MatchUNet(config).double().eval()
    batch = _double([_inputs(seed=2)[0]])
    fixed = network.point_pair_features

    def scaled(p_ref, n_ref, p_nb, n_nb, radius):  # the features as they were computed before the fix
        features = fixed(p_ref, n_ref, p_nb, n_nb, radius)
        return torch.cat([features[..., :1], features[..., 1:3] * radius, features[..., 3:]], dim=-1)

    with torch.no_grad():
        monkeypatch.setattr(network, "point_pair_features", scaled)
        before = net(batch)
        monkeypatch.setattr(network, "point_pair_features", fixed)
        assert adopt_scaled_ppf(net) == (6 if fusion == "lft" else 3)
        after = net(batch)
    for key in ("p_coarse", "q_coarse", "p_fine", "q_fine"):
        torch.testing.assert_close(after[key], before[key], rtol=1e-9, atol=1e-9)


def test_weights_files_say_their_ppf_features_and_old_files_are_carried_over(tmp_path):
    from binpick.perception.matchu.checkpoint import (
        PPF_FEATURES,
        PPF_FEATURES_KEY,
        load_weights,
        save_weights,
    )

    torch.manual_seed(4)
    net = MatchUNet(NetworkConfig(d_point=32, d_model=64, d_fine=32, heads=4))
    path = save_weights(tmp_path / "new.pt", net, SMALL, {})
    assert torch.load(path, weights_only=False)[PPF_FEATURES_KEY] == PPF_FEATURES
    loaded, _, _ = load_weights(path)
    weight = "point_encoder.ppf_mlp.0.weight"
    torch.testing.assert_close(loaded.state_dict()[weight], net.state_dict()[weight])
    old = torch.load(path, weights_only=False)
    del old[PPF_FEATURES_KEY]
    torch.save(old, tmp_path / "old.pt")
    carried, _, _ = load_weights(tmp_path / "old.pt")
    expected = net.state_dict()[weight].clone()
    expected[:, 1:3] *= network_point_radius()
    torch.testing.assert_close(carried.state_dict()[weight], expected)


def network_point_radius() -> float:
    from binpick.perception.matchu.network import POINT_RADIUS

    return POINT_RADIUS
