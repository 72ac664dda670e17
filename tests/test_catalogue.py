"""Catalogues of a user's parts: files, folders and BOP models; symmetries from the shape; scenes,
environments and campaigns drawing from them; bad entries named."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from binpick.objects.catalogue import load_catalogue
from binpick.objects.errors import CatalogueError
from binpick.objects.symmetry import detect_symmetries
from binpick.tasks.grasping.jaw_grasps import jaw_graspable

from planning_helpers import planning_scene

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = str(ROOT / "objects" / "examples" / "parts" / "catalogue.toml")


def _write(folder: Path, text: str, name: str = "catalogue.toml") -> str:
    path = folder / name
    path.write_text(text)
    return str(path)


def _box(folder: Path, name: str, extents=(40.0, 30.0, 20.0)) -> None:
    trimesh.creation.box(extents=extents).export(folder / f"{name}.stl")


def test_the_example_catalogue_loads_with_colours_masses_and_symmetries():
    catalogue = load_catalogue(EXAMPLE)
    assert catalogue.names == ["bracket", "flange", "pin", "hex_spacer", "t_block"]
    pin, hex_spacer = catalogue.model("pin"), catalogue.model("hex_spacer")
    assert pin.source == "catalogue" and 0.05 < pin.diameter < 0.07  # 60 mm long, read in mm
    assert len(pin.symmetries_continuous) == 1 and abs(pin.symmetries_continuous[0].axis[2]) > 0.99
    assert len(hex_spacer.symmetries_discrete) == 11  # D6: 5 turns about the axis, 6 flips
    assert tuple(pin.texture[0, 0]) == (60, 60, 65)  # the catalogue's colour, untextured STL
    assert all(jaw_graspable(catalogue.model(n)) for n in catalogue.names)


@pytest.mark.parametrize(
    ("mesh", "expected"),
    [
        (trimesh.creation.box(extents=(0.04, 0.06, 0.08)), (3, 0)),  # three flips
        (trimesh.creation.box(extents=(0.05, 0.05, 0.08)), (7, 0)),  # a square prism: D4
        (trimesh.creation.cylinder(0.03, 0.1, sections=64), (1, 1)),  # axis + one flip
        (trimesh.creation.cone(0.03, 0.08, sections=64), (0, 1)),
    ],
)
def test_symmetries_are_detected_from_the_shape(mesh, expected):
    discrete, continuous = detect_symmetries(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    assert (len(discrete), len(continuous)) == expected
    for transform in discrete:  # each maps the surface onto itself
        rotated = trimesh.Trimesh(mesh.vertices @ transform[:3, :3].T + transform[:3, 3], mesh.faces)
        assert np.abs(np.sort(rotated.bounds, axis=0) - np.sort(mesh.bounds, axis=0)).max() < 2e-3


def test_draws_follow_copies_and_weights(tmp_path):
    _box(tmp_path, "a")
    _box(tmp_path, "b", (30.0, 30.0, 50.0))
    spec = _write(
        tmp_path,
        '[[object]]\nmesh = "a.stl"\nunits = "mm"\ncopies = 3\n\n'
        '[[object]]\nmesh = "b.stl"\nunits = "mm"\nweight = 2\n',
    )
    catalogue = load_catalogue(spec)
    bins = [catalogue.draw(8, np.random.default_rng(k)) for k in range(3)]
    assert all(b.count("a") == 3 and b.count("b") == 5 for b in bins)
    assert catalogue.draw(8, np.random.default_rng(1)) == bins[1]  # seeded
    with pytest.raises(CatalogueError, match="3 fixed copies per bin, more than the 2 objects"):
        catalogue.draw(2, np.random.default_rng(0))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[[object]]\nmesh = "missing.stl"\n', "part 'missing': mesh file .* does not exist"),
        ('[[object]]\nmesh = "a.stl"\n\n[[object]]\nmesh = "a.stl"\n', "the name 'a' is used twice"),
        ('[[object]]\nmesh = "a.stl"\ncolour = [1, 2, 3]\n', r"part 'a': unknown keys \['colour'\]"),
        ('[[object]]\nmesh = "a.stl"\ncolor = [300, 0, 0]\n', "part 'a': color must be three integers"),
        ('[[object]]\nmesh = "a.stl"\ncopies = -1\n', "part 'a': copies must be"),
        ('title = "my parts"\n', "lists no parts"),
        ("this is = not toml [", "is not valid TOML"),
        ('[[object]]\nmesh = "a.stl"\ntexture = "nope.png"\n', "part 'a': texture file .* does not exist"),
        (
            '[[object]]\nmesh = "a.stl"\ntexture = "a.stl"\ncolor = [1, 2, 3]\n',
            "a color or a texture, not both",
        ),
    ],
)
def test_bad_catalogues_name_the_entry_and_the_reason(tmp_path, text, message):
    _box(tmp_path, "a")
    with pytest.raises(CatalogueError, match=message):
        load_catalogue(_write(tmp_path, text))


def test_wrong_units_are_refused_when_the_part_is_built(tmp_path):
    _box(tmp_path, "tiny", (0.05, 0.04, 0.03))  # 0.05 mm across when read as mm
    _box(tmp_path, "huge", (50.0, 40.0, 30.0))  # 50 m across when read as m
    catalogue = load_catalogue(
        _write(
            tmp_path,
            '[[object]]\nmesh = "tiny.stl"\nunits = "mm"\n\n[[object]]\nmesh = "huge.stl"\nunits = "m"\n',
        )
    )
    for name in ("tiny", "huge"):
        with pytest.raises(CatalogueError, match=f"part '{name}'"):
            catalogue.model(name)


def test_a_folder_of_meshes_is_a_catalogue(tmp_path):
    _box(tmp_path, "one")
    _box(tmp_path, "two", (25.0, 25.0, 60.0))
    (tmp_path / "notes.txt").write_text("not a mesh")
    catalogue = load_catalogue(str(tmp_path))
    assert catalogue.names == ["one", "two"] and catalogue.model("two").metadata["units"] == "mm"


def test_bop_models_are_a_catalogue(tmp_path):
    from binpick.sim import SceneConfig
    from binpick.sim.bop import export_dataset

    export_dataset(
        tmp_path, split="test", n_scenes=1, seed=3, config=SceneConfig(num_objects=2), progress=False
    )
    catalogue = load_catalogue(f"bop:{tmp_path}")
    info = json.loads((tmp_path / "models" / "models_info.json").read_text())
    assert len(catalogue.names) == len(info)
    model = catalogue.model(catalogue.names[0])
    assert model.source == "bop" and 0.03 < model.diameter < 0.3


def test_scene_and_campaign_from_the_example_catalogue(tmp_path):
    from binpick.sim import BinScene, SceneConfig
    from binpick.tasks.campaign import CampaignConfig, run_campaign

    with BinScene(SceneConfig(num_objects=6, catalogue=EXAMPLE), seed=4) as scene:
        assert {i.name for i in scene.instances} <= set(load_catalogue(EXAMPLE).names)
        capture = scene.capture()
        assert len(capture.ids) >= 4  # most of the six parts are seen
    config = CampaignConfig.of(
        estimators=("oracle",), episodes=1, objects=3, catalogue=EXAMPLE, segmenter="gt", overlay_episodes=0
    )
    result = run_campaign(config, tmp_path / "run", progress=False)
    assert result.summary["estimators"]["oracle"]["attempts"] >= 3
    assert "catalogue" in (tmp_path / "run" / "summary.md").read_text()


def test_objects_check_and_list_a_catalogue(tmp_path):
    def binpick(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "binpick.tasks.cli", "objects", *args],
            capture_output=True,
            text=True,
            timeout=600,
        )

    listed = binpick("list", "--catalogue", EXAMPLE, "--json")
    assert listed.returncode == 0 and json.loads(listed.stdout)[0]["name"] == "bracket"
    _box(tmp_path, "ok")
    _box(tmp_path, "tiny", (0.05, 0.04, 0.03))
    spec = _write(
        tmp_path, '[[object]]\nmesh = "ok.stl"\nunits = "mm"\n\n[[object]]\nmesh = "tiny.stl"\nunits = "mm"\n'
    )
    checked = binpick("check", "--catalogue", spec, "--no-grasps")
    assert checked.returncode == 2 and "1 of 2 parts failed: tiny" in checked.stderr
    assert json.loads(checked.stdout)["ok"]["extent_mm"] == [40.0, 30.0, 20.0]


def test_a_texture_file_is_projected_onto_an_stl_part(tmp_path):
    import cv2

    _box(tmp_path, "crate", (40.0, 40.0, 40.0))
    image = np.zeros((64, 64, 3), np.uint8)
    image[:, :32] = (0, 0, 255)  # left half red (OpenCV writes BGR)
    image[:, 32:] = (255, 0, 0)  # right half blue
    cv2.imwrite(str(tmp_path / "label.png"), image)
    (tmp_path / "broken.png").write_text("not an image")
    catalogue = load_catalogue(
        _write(
            tmp_path,
            '[[object]]\nmesh = "crate.stl"\ntexture = "label.png"\n\n'
            '[[object]]\nname = "broken"\nmesh = "crate.stl"\ntexture = "broken.png"\n',
        )
    )
    model = catalogue.model("crate")
    assert model.texture.shape == (64, 64, 3) and model.face_uvs.min() >= 0 and model.face_uvs.max() <= 1
    colours = model.sample_surface(2000, np.random.default_rng(0)).colors
    red = np.all(np.abs(colours - [1, 0, 0]) < 0.1, axis=1).mean()
    blue = np.all(np.abs(colours - [0, 0, 1]) < 0.1, axis=1).mean()
    assert 0.35 < red < 0.65 and 0.35 < blue < 0.65  # both halves of the label on every side
    with pytest.raises(CatalogueError, match=r"part 'broken': texture .* not an image"):
        catalogue.model("broken")


def test_training_refuses_a_catalogue_holding_a_held_out_scan(tmp_path):
    """A test-split scan re-exported as a user's STL in mm, under another name, is still refused."""
    from binpick.objects.catalogue import refuse_held_out_parts
    from binpick.objects.library import load_object, split_names

    held_out = load_object(split_names("test")[0])
    trimesh.Trimesh(held_out.vertices * 1000, held_out.faces, process=False).export(tmp_path / "my_part.stl")
    with pytest.raises(CatalogueError, match=f"its mesh is the test-split object '{held_out.name}'"):
        refuse_held_out_parts(str(tmp_path), "MatchU training")
    trained = subprocess.run(
        [
            sys.executable,
            "-m",
            "binpick.tasks.cli",
            "segmenter",
            "train",
            "--out",
            str(tmp_path / "run"),
            "--catalogue",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert trained.returncode != 0 and "segmenter training refuses it" in trained.stderr
    assert not (tmp_path / "run" / "cache").exists()  # nothing rendered
    refuse_held_out_parts(EXAMPLE, "MatchU training")  # the example parts are the user's own


def test_a_dense_bin_of_30_parts_settles_in_the_tray_and_the_planner_works_on_it():
    """30 copies drawn from the example parts: all at rest inside the tray, and a grasp is planned from
    the true pose of some part around what the depth image shows, trying the parts from the top down as a
    robot would. (Which parts end on top is chaotic: mujoco 4.1 and 4.2 settle this bin differently, and
    in seeds 1-6 of either only 0-4 of the 8 topmost parts had a collision-free grasp, but every bin had
    at least one.)"""
    from binpick.sim import BinScene, SceneConfig
    from binpick.sim.config import MAX_OBJECTS
    from binpick.sim.panda import PANDA
    from binpick.tasks.grasping.ik import ArmIK
    from binpick.tasks.grasping.planner import GraspPlanner

    assert MAX_OBJECTS >= 30
    with BinScene(SceneConfig(num_objects=30, catalogue=EXAMPLE), seed=1) as scene:
        assert len(scene.instances) == 30
        half = np.array(scene.config.bin.inner_size[:2]) / 2 + 0.003
        centre = np.array(scene.config.bin.center_xy)
        for instance in scene.instances:
            assert np.all(np.abs(instance.T_world_obj[:2, 3] - centre) <= half), instance.name
        capture = scene.capture()
        planner = GraspPlanner(planning_scene(scene), ArmIK(PANDA.ready))
        details = []
        for instance in sorted(scene.instances, key=lambda i: -i.T_world_obj[2, 3]):
            plan = planner.plan(
                scene.object_pose(instance.instance_id),
                scene.object_models[instance.instance_id - 1],
                observation=capture.observation,
                target_mask=capture.truth.mask == instance.instance_id,
            )
            if plan.ok:
                break
            details.append(f"{instance.name}: {plan.detail}")
        assert plan.ok, details


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[[object]]\nname = "../x"\nmesh = "a.stl"\n', "part name '../x' is not a safe name"),
        ('[[object]]\nname = "/x"\nmesh = "a.stl"\n', "part name '/x' is not a safe name"),
        ('[[object]]\nname = ".hidden"\nmesh = "a.stl"\n', "part name '.hidden' is not a safe name"),
        ('[[object]]\nname = "a b"\nmesh = "a.stl"\n', "part name 'a b' is not a safe name"),
        ('[[object]]\nmesh = "../outside.stl"\n', "part 'outside': mesh file '../outside.stl' lies outside"),
        ('[[object]]\nmesh = "link.stl"\n', "part 'link': mesh file 'link.stl' lies outside"),
        (
            '[[object]]\nmesh = "a.stl"\ntexture = "../label.png"\n',
            "texture file '../label.png' lies outside",
        ),
        ('[[object]]\nmesh = "a.stl"\nmass = nan\n', "part 'a': mass must be a finite positive number"),
        ('[[object]]\nmesh = "a.stl"\ndensity = inf\n', "part 'a': density must be a finite positive number"),
        ('[[object]]\nmesh = "a.stl"\nweight = nan\n', "part 'a': weight must be a finite number"),
        ('[[object]]\nmesh = "a.stl"\ncopies = true\n', "part 'a': copies must be a whole number"),
        ("[[object]]\nmesh = 5\n", "mesh must be a file name"),
        (
            '[[object]]\nmesh = "a.stl"\nsymmetries = {turns = 2}\n',
            r"symmetries table has unknown keys \['turns'\]",
        ),
        ('[[object]]\nmesh = "a.stl"\nsymmetries = {discrete = [[1, 2, 3]]}\n', "16 finite numbers each"),
        (
            '[[object]]\nmesh = "a.stl"\nsymmetries = {discrete = [[2,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]]}\n',
            "rotation is not a rotation",
        ),
        (
            '[[object]]\nmesh = "a.stl"\nsymmetries = {continuous = [{axis = [0, 0, 0]}]}\n',
            "a non-zero axis",
        ),
        ('[[object]]\nmesh = "a.stl"\nsymmetries = {continuous = [5]}\n', "continuous entries are"),
    ],
)
def test_hostile_catalogue_entries_are_refused_with_the_entry_named(tmp_path, text, message):
    folder = tmp_path / "parts"
    folder.mkdir()
    _box(folder, "a")
    _box(tmp_path, "outside")
    (tmp_path / "label.png").write_bytes(b"")
    (folder / "link.stl").symlink_to(tmp_path / "outside.stl")
    with pytest.raises(CatalogueError, match=message):
        load_catalogue(_write(folder, text))


def test_files_outside_the_catalogue_folder_load_when_the_user_allows_it(tmp_path, monkeypatch):
    folder = tmp_path / "parts"
    folder.mkdir()
    _box(tmp_path, "outside")
    text = f'[[object]]\nmesh = "{tmp_path / "outside.stl"}"\nunits = "mm"\n'
    with pytest.raises(CatalogueError, match="lies outside the catalogue's folder"):
        load_catalogue(_write(folder, text))
    monkeypatch.setenv("BINPICK_CATALOGUE_FILES", "anywhere")
    load_catalogue.cache_clear()
    assert load_catalogue(_write(folder, text, "other.toml")).names == ["outside"]


def test_a_folder_catalogue_refuses_a_link_out_of_it_and_an_unsafe_file_name(tmp_path):
    folder = tmp_path / "parts"
    folder.mkdir()
    _box(tmp_path, "outside")
    (folder / "link.stl").symlink_to(tmp_path / "outside.stl")
    with pytest.raises(CatalogueError, match=r"mesh file 'link\.stl' lies outside"):
        load_catalogue(str(folder))
    (folder / "link.stl").unlink()
    _box(folder, "my part")
    with pytest.raises(CatalogueError, match="part name 'my part' is not a safe name"):
        load_catalogue.cache_clear() or load_catalogue(str(folder))
