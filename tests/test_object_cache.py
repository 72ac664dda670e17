"""Convex decomposition and grasp caches: content-keyed, computed once, safe for concurrent writers."""

from __future__ import annotations

import multiprocessing
import warnings

import numpy as np
import pytest

from binpick.objects import cache, collision
from binpick.objects.procedural import procedural_object
from binpick.tasks.grasping import jaw_grasps as grasps
from binpick.tasks.grasping.jaw_grasps import jaw_grasps


@pytest.fixture
def tmp_cache(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "cache"))
    return tmp_path / "cache"


def _fresh(seed: int):
    return procedural_object(seed)  # a new ObjectModel: no in-memory memo


def test_second_load_does_not_recompute(tmp_cache, monkeypatch):
    calls = {"parts": 0, "grasps": 0}
    real_parts, real_grasps = collision.convex_parts, grasps.sample_antipodal_grasps

    def counting_parts(*args, **kwargs):
        calls["parts"] += 1
        return real_parts(*args, **kwargs)

    def counting_grasps(*args, **kwargs):
        calls["grasps"] += 1
        return real_grasps(*args, **kwargs)

    monkeypatch.setattr(collision, "convex_parts", counting_parts)
    monkeypatch.setattr(grasps, "sample_antipodal_grasps", counting_grasps)
    first = _fresh(3)
    parts_a, grasps_a = first.collision_parts, jaw_grasps(first)
    second = _fresh(3)
    parts_b, grasps_b = second.collision_parts, jaw_grasps(second)
    assert calls == {"parts": 1, "grasps": 1}
    assert len(parts_a) == len(parts_b)
    np.testing.assert_array_equal(grasps_a.poses, grasps_b.poses)
    assert any(tmp_cache.joinpath("collision").iterdir()) and any(tmp_cache.joinpath("grasps").iterdir())


def test_corrupt_entry_is_recomputed(tmp_cache):
    model = _fresh(4)
    key = f"{model.mesh_hash}-{collision.DECOMPOSITION_VERSION}"
    cache.entry_path("collision", key).write_bytes(b"garbage")
    assert len(model.collision_parts) >= 1


def test_a_truncated_entry_is_recomputed(tmp_cache):
    path = cache.store("truncated", "key", {"x": np.arange(1000.0)})
    path.write_bytes(path.read_bytes()[:300])  # a zip whose end is missing
    assert cache.load("truncated", "key") is None


def _writer(args):
    root, value = args
    import os

    os.environ[cache.CACHE_ENV] = root
    for _ in range(20):
        cache.store("race", "same-key", {"x": np.full(10000, value)})
    return True


def test_concurrent_writers_never_leave_a_partial_file(tmp_cache):
    context = multiprocessing.get_context("spawn")
    with context.Pool(2) as pool:
        assert all(pool.map(_writer, [(str(tmp_cache), 1.0), (str(tmp_cache), 1.0)]))
    data = cache.load("race", "same-key")
    assert data is not None and data["x"].shape == (10000,)
    leftovers = [p for p in (tmp_cache / "race").iterdir() if p.suffix == ".tmp"]
    assert not leftovers


def test_decomposition_falls_back_to_the_hull_with_a_warning(tmp_cache, monkeypatch):
    import vhacdx

    def broken(*args, **kwargs):
        raise RuntimeError("simulated V-HACD failure")

    monkeypatch.setattr(vhacdx, "compute_vhacd", broken)
    model = next(
        procedural_object(s) for s in range(100) if procedural_object(s).metadata["kind"] == "extrusion"
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parts = collision.decompose(model.vertices, model.faces)
    assert len(parts) == 1
    assert any(issubclass(w.category, collision.DecompositionWarning) for w in caught)


def test_concave_objects_get_several_convex_parts(tmp_cache):
    from binpick.objects import load_object

    bowl = load_object("black_bowl")
    assert len(collision.convex_parts(bowl.vertices, bowl.faces)) > 1
    box = next(procedural_object(s) for s in range(50) if procedural_object(s).metadata["kind"] == "box")
    assert len(collision.convex_parts(box.vertices, box.faces)) == 1


def test_flat_convex_parts_are_left_out_of_the_collision_model():
    """A decomposition part with coplanar vertices (MuJoCo cannot hull it) never reaches the scene."""
    from binpick.objects.collision import _solid

    square = np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0.01, 0.01, 0]], dtype=float)
    tetra = np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]], dtype=float)
    assert not _solid(square) and _solid(tetra)
