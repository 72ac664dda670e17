"""binpick installs as one package beside a user's code: nothing but `binpick` at the top level, the
environments a module-prefixed `gym.make` away, and a user's own `tasks.py`, `sim.py` and `objects/`
untouched by it."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import tomllib
import zipfile
from pathlib import Path

import pytest
from setuptools import find_packages

ROOT = Path(__file__).resolve().parents[1]


def _fresh_environment() -> dict[str, str]:
    """This environment less what binpick set in this process (the GL backend, the numerics pins):
    what a user's shell would hand a new process."""
    from binpick.tasks.numerics import LEVELS, VARIABLE

    ours = {"PYTHONPATH", "MUJOCO_GL", VARIABLE, *(k for level in LEVELS.values() for k in level)}
    return {k: v for k, v in os.environ.items() if k not in ours}


def run_python(args: list[str], cwd: Path, timeout: int = 600) -> subprocess.CompletedProcess:
    env = _fresh_environment()
    return subprocess.run(
        [sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )


def test_the_package_list_names_every_package_folder():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    folders = {
        f"binpick.{name}"
        for name in find_packages(ROOT, include=["sim*", "perception*", "tasks*", "objects*"])
    }
    assert listed == folders | {"binpick"}


def test_the_wheel_holds_one_top_level_package(tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path),
            str(ROOT),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    (wheel,) = tmp_path.glob("binpick-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    top_level = {name.split("/", 1)[0] for name in names if not name.split("/", 1)[0].endswith(".dist-info")}
    assert top_level == {"binpick"}
    for shipped in (
        "binpick/perception/matchu/checkpoints/matchu_lft.pt",
        "binpick/perception/segmentation/checkpoints/segmenter.pt",
        "binpick/objects/splits.json",
        "binpick/objects/examples/parts/catalogue.toml",
    ):
        assert shipped in names
    (entry_points,) = [name for name in names if name.endswith(".dist-info/entry_points.txt")]
    text = zipfile.ZipFile(wheel).read(entry_points).decode()
    assert "binpick = binpick.tasks.pytest_plugin" in text and "binpick = binpick.tasks.cli:main" in text


def test_any_binpick_import_registers_the_environments(tmp_path):
    code = (
        "import gymnasium as gym\n"
        "assert 'binpick/BinPick-v0' not in gym.registry\n"
        "import binpick.objects.errors\n"
        "print(sorted(k for k in gym.registry if k.startswith('binpick/')))\n"
    )
    result = run_python(["-c", code], cwd=tmp_path)
    assert result.stdout.split() == ["['binpick/BinPick-v0',", "'binpick/BinPickEEF-v0']"], result.stderr


def test_gym_make_needs_no_import_of_binpick(tmp_path):
    code = (
        "import sys, gymnasium as gym\n"
        "env = gym.make('binpick:binpick/BinPick-v0', estimator='oracle', num_objects=1)\n"
        "print(type(env.unwrapped).__module__)\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('sim', 'tasks', 'objects', 'perception')))\n"
        "env.close()\n"
    )
    result = run_python(["-c", code], cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == ["binpick.tasks.envs.pick", "[]"]


def test_importing_binpick_sets_only_the_gl_backend_and_the_numerics_pins_the_user_left_unset(tmp_path):
    from binpick.tasks.numerics import LEVELS, chosen_level

    code = (
        "import os\n"
        "import cv2, open3d, torch, trimesh  # opencv sets LD_LIBRARY_PATH itself: not binpick's doing\n"
        "before = dict(os.environ)\n"
        "import binpick.tasks.campaign, binpick.perception, binpick.sim, binpick.objects\n"
        "changed = {k for k in set(before) | set(os.environ) if before.get(k) != os.environ.get(k)}\n"
        "changed.discard('PYOPENGL_PLATFORM')  # set by mujoco itself when it loads the backend\n"
        "print(sorted(changed), os.environ['MUJOCO_GL'])\n"
    )
    pins = sorted(LEVELS.get(chosen_level("auto"), {}))
    assert run_python(["-c", code], cwd=tmp_path).stdout.strip() == f"{sorted(['MUJOCO_GL', *pins])} egl"
    chosen = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env=_fresh_environment() | {"MUJOCO_GL": "osmesa", "BINPICK_NUMERICS": "native"},
        capture_output=True,
        text=True,
    )
    assert chosen.stdout.strip() == "[] osmesa"


@pytest.mark.e2e
def test_a_user_repository_with_tasks_sim_and_objects_keeps_working(tmp_path):
    project = tmp_path / "user_project"
    (project / "objects").mkdir(parents=True)
    (project / "tasks.py").write_text("def build():\n    return 'the user invoke task'\n")
    (project / "sim.py").write_text("NAME = 'the user sim module'\n")
    (project / "objects" / "__init__.py").write_text("KIND = 'the user objects package'\n")
    (project / "test_cell.py").write_text(
        textwrap.dedent(
            """
            import objects
            import sim
            import tasks


            def test_the_users_modules_are_their_own():
                assert tasks.build() == "the user invoke task"
                assert sim.NAME == "the user sim module" and objects.KIND == "the user objects package"


            def test_the_oracle_picks(assert_pick_rate):
                summary = assert_pick_rate("oracle", min_rate=0.5, episodes=1, objects=1)
                assert summary["attempts"] >= 1
            """
        )
    )
    result = run_python(["-m", "pytest", "-q", "-p", "no:cacheprovider", "test_cell.py"], cwd=project)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "2 passed" in result.stdout
