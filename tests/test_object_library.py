"""The shipped and procedural object library: splits, sampling, symmetries, caches, grasps."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from binpick.objects import load_object, split_names
from binpick.objects.library import build_split_file, split_file, split_of
from binpick.objects.procedural import KINDS, procedural_object
from binpick.objects.shipped import shipped_objects
from binpick.tasks.grasping.jaw_grasps import why_not_pickable


def test_test_split_is_the_hope_objects_only():
    names = split_names("test")
    assert len(names) >= 25
    assert all(shipped_objects()[n].source == "hope" for n in names)
    hope = {n for n, e in shipped_objects().items() if e.source == "hope"}
    assert set(names) == hope


def test_split_file_matches_the_installed_assets():
    recomputed = build_split_file(why_not_pickable)
    stored = split_file()
    assert tuple(recomputed["test"]) == stored.test
    assert tuple(recomputed["train_shipped"]) == stored.train_shipped
    assert tuple(recomputed["val_shipped"]) == stored.val_shipped


def test_validation_objects_are_neither_trained_nor_tested_on():
    val, test = split_names("val"), split_names("test")
    train = split_names("train", n_procedural=2000)
    assert not set(val) & (set(train) | set(test))
    shipped_val = [n for n in val if not n.startswith("proc-")]
    val_hashes = {load_object(n).mesh_hash for n in shipped_val}
    train_hashes = {load_object(n).mesh_hash for n in train if not n.startswith("proc-")}
    assert not val_hashes & train_hashes  # whole mesh families are held out, texture variants included
    assert split_of("proc-1000004") == "val" and split_of("proc-4") == "train"


def test_near_symmetric_validation_parts_differ_from_their_flip_only_by_their_label():
    """`val-near-symmetric`: validation parts (out of the default draw and of training), textured cans
    and boxes narrower at the top than at the bottom, watertight, with no declared symmetry and a
    texture that is not the same on opposite faces."""
    import trimesh
    from scipy.spatial import cKDTree

    from binpick.objects.procedural import NEAR_SYMMETRIC_KINDS

    names = split_names("val-near-symmetric")
    assert len(names) == 40 and not set(names) & (set(split_names("val")) | set(split_names("train")))
    assert {split_of(n) for n in names} == {"val"}
    kinds = set()
    for name in names[:12]:
        model = load_object(name)
        kinds.add(model.metadata["kind"])
        assert model.metadata["textured"] and not len(model.symmetries_discrete)
        assert not model.symmetries_continuous
        mesh = trimesh.Trimesh(model.vertices, model.faces)
        assert mesh.is_watertight and np.sort(model.bbox_size)[0] <= 0.075
        z = model.vertices[:, 2]
        width = [np.ptp(model.vertices[np.isclose(z, end), 0]) for end in (z.min(), z.max())]
        assert 0.88 < width[1] / width[0] < 0.97  # the top end 4-10 % narrower
        # Turned end for end (180 deg about x through the centre), the part shows other colours.
        sample = model.sample_surface(6000, np.random.default_rng(0))
        centre = (model.vertices.min(0) + model.vertices.max(0)) / 2
        flipped = (sample.points - centre) * [1, -1, -1] + centre
        _, nearest = cKDTree(sample.points).query(flipped)
        assert np.abs(sample.colors - sample.colors[nearest]).sum(1).mean() > 0.15, name
    assert kinds == set(NEAR_SYMMETRIC_KINDS)


def test_train_and_test_share_no_object_by_name_or_mesh():
    test = split_names("test")
    train = split_names("train", n_procedural=60)
    assert not set(test) & set(train)
    test_hashes = {load_object(n).mesh_hash for n in test}
    train_hashes = {load_object(n).mesh_hash for n in train}
    assert not test_hashes & train_hashes


def test_test_objects_are_textured_and_sized_in_metres():
    textured = 0
    for name in split_names("test"):
        model = load_object(name)
        textured += model.texture.shape[0] >= 256 and model.texture.shape[1] >= 256
        assert 0.05 < model.diameter < 0.25, (name, model.diameter)
        np.testing.assert_allclose(model.vertices.min(0) + model.vertices.max(0), 0, atol=1e-9)
    assert textured >= 25  # blue_ketchup is LIBERO-PRO's deliberately untextured variant


def test_mjcf_scale_is_honoured():
    # bigger_alphabet_soup is the alphabet soup mesh with scale 0.015 instead of 0.01 in its MJCF.
    small, big = load_object("alphabet_soup"), load_object("bigger_alphabet_soup")
    np.testing.assert_allclose(big.bbox_size / small.bbox_size, 1.5, rtol=1e-3)
    # bigger_milk scales milk's mesh by (0.01125, 0.0075, 0.015) vs 0.0075: non-uniform.
    ratio = np.sort(load_object("bigger_milk").bbox_size / load_object("milk").bbox_size)
    np.testing.assert_allclose(ratio, [1.0, 1.5, 2.0], rtol=2e-3)


def test_unknown_object_name():
    from binpick.objects import UnknownObjectError

    with pytest.raises(UnknownObjectError, match="unknown object 'teapot'"):
        load_object("teapot")
    assert split_of("ketchup") == "test"
    assert split_of("proc-7") == "train"


def test_procedural_objects_are_seeded_and_distinct():
    hashes = [procedural_object(seed).mesh_hash for seed in range(500)]
    assert len(set(hashes)) == 500
    assert procedural_object(123).mesh_hash == procedural_object(123).mesh_hash
    kinds = {procedural_object(seed).metadata["kind"] for seed in range(40)}
    assert kinds == set(KINDS)


def test_procedural_objects_fit_the_hand_and_are_closed():
    import trimesh

    for seed in range(25):
        model = procedural_object(seed)
        assert np.sort(model.bbox_size)[0] <= 0.075
        mesh = trimesh.Trimesh(model.vertices, model.faces)
        assert mesh.is_watertight, model.metadata
        assert mesh.volume > 0, model.metadata  # outward normals


def test_surface_samples_lie_on_the_mesh_with_outward_normals():
    import open3d as o3d

    for name in ("ketchup", "proc-3", "proc-8"):
        model = load_object(name)
        sample = model.sample_surface(3000, np.random.default_rng(1))
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(model.vertices.astype(np.float32), model.faces.astype(np.uint32))
        distance = scene.compute_distance(sample.points.astype(np.float32)).numpy()
        assert distance.max() < 1e-6, name
        np.testing.assert_allclose(np.linalg.norm(sample.normals, axis=1), 1, atol=1e-6)
        assert sample.colors.shape == (3000, 3)
        assert sample.colors.min() >= 0 and sample.colors.max() <= 1


def test_sampling_is_deterministic_for_a_seed():
    model = load_object("proc-2")
    a = model.sample_surface(500, np.random.default_rng(7))
    b = model.sample_surface(500, np.random.default_rng(7))
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.colors, b.colors)


def test_the_visible_surface_leaves_out_what_no_camera_outside_sees(tmp_path, monkeypatch):
    """A closed box holding a card inside (a book's pages, a CAD model's inner parts): the visible
    surface is the box's, none of the card's; a bowl's inside, open to the camera, stays in."""
    import trimesh

    from binpick.objects import cache
    from binpick.objects.model import ObjectModel

    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "cache"))
    box = trimesh.creation.box((0.06, 0.08, 0.03))
    card = trimesh.creation.box((0.04, 0.06, 0.002))
    bowl = trimesh.creation.annulus(0.03, 0.04, 0.03)  # a pipe: its inner wall is seen down its bore
    for parts, inside in (([box, card], card), ([bowl], None)):
        mesh = trimesh.util.concatenate(parts)
        faces = np.asarray(mesh.faces)
        model = ObjectModel(
            name="boxed",
            source="test",
            vertices=np.asarray(mesh.vertices),
            faces=faces,
            face_uvs=np.zeros((len(faces), 3, 2), np.float32),
            texture=np.full((4, 4, 3), 128, np.uint8),
        )
        surface = model.visible_surface
        assert len(surface.points) == 16384
        np.testing.assert_array_equal(
            surface.points,
            ObjectModel(
                **{
                    k: getattr(model, k)
                    for k in ("name", "source", "vertices", "faces", "face_uvs", "texture")
                }
            ).visible_surface.points,
        )  # seeded by content: the same samples on every load
        if inside is not None:
            assert not np.any(np.all(np.abs(surface.points) < np.array([0.0201, 0.0301, 0.0011]), axis=1))
            everything = model.sample_surface(4000, np.random.default_rng(0))
            assert np.mean(np.all(np.abs(everything.points) < [0.0201, 0.0301, 0.0011], axis=1)) > 0.15
        else:
            radius = np.linalg.norm(surface.points[:, :2], axis=1)
            assert np.mean(radius < 0.0301) > 0.3  # the inner wall


def test_textured_sample_colours_come_from_the_texture():
    model = next(procedural_object(s) for s in range(50) if procedural_object(s).metadata["textured"])
    palette = np.unique(model.texture.reshape(-1, 3), axis=0) / 255.0
    colours = model.sample_surface(1000, np.random.default_rng(0)).colors
    nearest = np.min(np.linalg.norm(colours[:, None] - palette[None], axis=2), axis=1)
    # bilinear filtering blends neighbours only at pattern edges
    assert np.median(nearest) < 1e-6


def test_symmetries_follow_bop_conventions():
    cylinder = next(
        procedural_object(s)
        for s in range(200)
        if procedural_object(s).metadata
        == {**procedural_object(s).metadata, "kind": "cylinder", "textured": False}
    )
    transforms = cylinder.symmetry_transforms(continuous_steps=36)
    assert transforms.shape == (72, 4, 4)  # 36 rotations x (identity, flip)
    np.testing.assert_allclose(transforms[0], np.eye(4))
    # every symmetry maps the mesh onto itself (vertex sets match up to discretisation)
    from scipy.spatial import cKDTree

    tree = cKDTree(cylinder.vertices)
    for transform in transforms[::7]:
        moved = cylinder.vertices @ transform[:3, :3].T + transform[:3, 3]
        assert tree.query(moved)[0].max() < 0.006
    assert len(load_object("ketchup").symmetry_transforms()) == 1  # textured: none


def test_objects_list_cli_json():
    out = subprocess.run(
        [sys.executable, "-m", "binpick.tasks.cli", "objects", "list", "--split", "test", "--json"],
        check=True,
        capture_output=True,
        text=True,
    )
    rows = json.loads(out.stdout)
    assert len(rows) >= 25
    assert all(r["split"] == "test" for r in rows)
    assert sum(r["textured"] for r in rows) >= 25
    graspable = [r for r in rows if r["graspable"]]
    assert len(graspable) >= 25
    assert all(r["grasps"] >= 50 for r in graspable), [(r["name"], r["grasps"]) for r in graspable]
    # bigger_milk is 81 mm on its thinnest side, wider than the 80 mm hand: listed, marked, not dropped
    milk = next(r for r in rows if r["name"] == "bigger_milk")
    assert not milk["graspable"]
    assert {"name", "source", "split", "diameter_mm", "grasps"} <= set(rows[0])


def test_objects_check_cli(box_file, tmp_path):
    ok = subprocess.run(
        [
            sys.executable,
            "-m",
            "binpick.tasks.cli",
            "objects",
            "check",
            str(box_file((40, 50, 90))),
            "--units",
            "mm",
        ],
        capture_output=True,
        text=True,
    )
    assert ok.returncode == 0, ok.stderr
    summary = json.loads(ok.stdout)
    assert summary["faces"] == 12 and summary["grasps"] >= 50
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\n")
    failed = subprocess.run(
        [sys.executable, "-m", "binpick.tasks.cli", "objects", "check", str(bad)],
        capture_output=True,
        text=True,
    )
    assert failed.returncode == 2
    assert "ObjectLoadError: mesh 'bad.obj' has 0 faces" in failed.stderr
