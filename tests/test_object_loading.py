"""Loading user meshes: units, validation errors, colours."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from binpick.objects import ObjectLoadError, load_mesh_file
from binpick.objects.mesh_io import detect_units


def test_declared_millimetres_become_metres(box_file):
    model = load_mesh_file(box_file((40, 60, 80)), units="mm")
    np.testing.assert_allclose(np.sort(model.bbox_size), [0.04, 0.06, 0.08], atol=1e-9)
    assert model.metadata["units"] == "mm"


def test_units_are_detected_and_recorded(box_file, caplog):
    caplog.set_level("INFO")
    model = load_mesh_file(box_file((40, 60, 80)))
    assert model.metadata["units"] == "mm"
    assert "units detected as 'mm'" in caplog.text
    metres = load_mesh_file(box_file((0.05, 0.05, 0.1), name="m"))
    assert metres.metadata["units"] == "m"


def test_centimetres(box_file):
    model = load_mesh_file(box_file((5, 5, 10)), units="cm")
    np.testing.assert_allclose(model.bbox_size.max(), 0.10, atol=1e-9)


def test_object_frame_is_bounding_box_centre(box_file, tmp_path):
    mesh = trimesh.creation.box(extents=(0.05, 0.05, 0.1))
    mesh.apply_translation([0.3, 0.0, 0.0])
    path = tmp_path / "shifted.ply"
    mesh.export(path)
    centred = load_mesh_file(path, units="m")
    np.testing.assert_allclose(centred.vertices.mean(axis=0), 0, atol=1e-9)
    kept = load_mesh_file(path, units="m", recentre=False)
    np.testing.assert_allclose(kept.vertices.mean(axis=0), [0.3, 0, 0], atol=1e-9)


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".stl", ".glb"])
def test_formats(box_file, suffix):
    model = load_mesh_file(box_file((40, 60, 80), suffix=suffix), units="mm")
    assert len(model.faces) == 12
    assert model.diameter == pytest.approx(np.sqrt(0.04**2 + 0.06**2 + 0.08**2), rel=1e-6)


def test_missing_file(tmp_path):
    with pytest.raises(ObjectLoadError, match="does not exist"):
        load_mesh_file(tmp_path / "nope.obj")


def test_unsupported_format(tmp_path):
    path = tmp_path / "model.xyz"
    path.write_text("1 2 3\n")
    with pytest.raises(ObjectLoadError, match=r"unsupported format '\.xyz'"):
        load_mesh_file(path)


def test_unknown_units(box_file):
    with pytest.raises(ObjectLoadError, match="units 'inch' unknown"):
        load_mesh_file(box_file(), units="inch")


def test_empty_mesh(tmp_path):
    path = tmp_path / "empty.obj"
    path.write_text("# nothing\nv 0 0 0\n")
    with pytest.raises(ObjectLoadError, match="0 faces"):
        load_mesh_file(path)


def test_non_finite_vertices(tmp_path):
    path = tmp_path / "nan.obj"
    path.write_text("v 0 0 0\nv 0.1 0 0\nv 0 nan 0\nv 0 0 0.1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    with pytest.raises(ObjectLoadError, match="NaN or infinite"):
        load_mesh_file(path, units="m")


def test_zero_volume(tmp_path):
    path = tmp_path / "flat.obj"
    path.write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0.1 0.1 0\nf 1 2 3\nf 2 4 3\n")
    with pytest.raises(ObjectLoadError, match="zero volume"):
        load_mesh_file(path, units="m")


def test_size_out_of_range_after_conversion(box_file):
    with pytest.raises(ObjectLoadError, match=r"2 m across after unit conversion; expected 0.01 to 0.5 m"):
        load_mesh_file(box_file((2000, 100, 100)), units="mm")


def test_size_that_fits_no_unit(box_file):
    with pytest.raises(ObjectLoadError, match="fits no unit"):
        load_mesh_file(box_file((0.001, 0.001, 0.002)))
    assert detect_units(150.0) == "mm"


def test_unreadable_file(tmp_path):
    path = tmp_path / "broken.glb"
    path.write_bytes(b"not a glb at all")
    with pytest.raises(ObjectLoadError, match="could not be read"):
        load_mesh_file(path)


def test_non_watertight_mesh_is_accepted(tmp_path):
    mesh = trimesh.creation.box(extents=(0.05, 0.05, 0.1))
    mesh.update_faces(np.arange(len(mesh.faces)) != 0)  # punch a hole
    path = tmp_path / "open.ply"
    mesh.export(path)
    model = load_mesh_file(path, units="m")
    assert len(model.faces) == 11


def test_vertex_colours_are_baked_into_the_texture(tmp_path):
    mesh = trimesh.creation.box(extents=(0.05, 0.05, 0.1))
    colours = np.zeros((len(mesh.faces), 4), dtype=np.uint8)
    colours[:, 3] = 255
    colours[: len(mesh.faces) // 2, 0] = 255  # half red faces
    colours[len(mesh.faces) // 2 :, 2] = 255  # half blue faces
    mesh.visual.face_colors = colours
    path = tmp_path / "coloured.ply"
    mesh.export(path)
    model = load_mesh_file(path, units="m")
    sample = model.sample_surface(2000, np.random.default_rng(0))
    red = (sample.colors[:, 0] > 0.9) & (sample.colors[:, 2] < 0.1)
    blue = (sample.colors[:, 2] > 0.9) & (sample.colors[:, 0] < 0.1)
    assert red.mean() > 0.3 and blue.mean() > 0.3
    assert (red | blue).mean() > 0.97


def test_a_mesh_declaring_ten_million_faces_is_refused_before_it_is_read(box_file):
    path = box_file(suffix=".stl")
    data = bytearray(path.read_bytes())
    assert not data.lstrip().lower().startswith(b"solid")  # trimesh writes binary STL
    data[80:84] = (10_000_000).to_bytes(4, "little")  # the header claims 10 M triangles
    path.write_bytes(bytes(data))
    with pytest.raises(ObjectLoadError, match="declares 10,000,000 faces, more than the limit of 500,000"):
        load_mesh_file(path, units="mm")


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply"])
def test_the_face_limit_can_be_changed_and_holds_for_every_format(box_file, monkeypatch, suffix):
    path = box_file(suffix=suffix)
    monkeypatch.setenv("BINPICK_MAX_MESH_FACES", "10")  # a box has 12
    with pytest.raises(ObjectLoadError, match="more than the limit of 10; simplify it"):
        load_mesh_file(path, units="mm")
    monkeypatch.setenv("BINPICK_MAX_MESH_FACES", "12")
    assert len(load_mesh_file(path, units="mm").faces) == 12
    monkeypatch.setenv("BINPICK_MAX_MESH_FACES", "many")
    with pytest.raises(ObjectLoadError, match="is not a whole number"):
        load_mesh_file(path, units="mm")


def test_a_huge_file_is_refused_by_its_size(tmp_path, monkeypatch):
    path = tmp_path / "huge.obj"
    path.write_bytes(b"# padding\n" * 2000)  # 20 kB: more than 10 faces can take
    monkeypatch.setenv("BINPICK_MAX_MESH_FACES", "10")
    with pytest.raises(ObjectLoadError, match="more than a mesh of 10 faces can be"):
        load_mesh_file(path, units="mm")


def test_the_diameter_of_many_hull_vertices_is_exact_in_bounded_memory():
    from scipy.spatial.distance import pdist

    from binpick.objects.geometry import diameter

    points = np.random.default_rng(0).normal(size=(6000, 3))
    points /= np.linalg.norm(points, axis=1, keepdims=True)  # every point on the hull
    assert diameter(points) == pytest.approx(float(pdist(points).max()), rel=1e-12)
