"""A renderer that cannot start says what to install."""

from __future__ import annotations

import mujoco
import pytest

from binpick.sim import RenderError
from binpick.sim.render import Renderer


def test_no_gl_backend_names_the_packages(monkeypatch):
    def no_gl(*args, **kwargs):
        raise RuntimeError("eglInitialize failed")

    from binpick.sim import render

    monkeypatch.setattr(render, "gl_context_class", lambda: no_gl)
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='0.1'/></worldbody></mujoco>")
    with pytest.raises(RenderError) as caught:
        Renderer(model, 64, 48)
    message = str(caught.value)
    assert "libegl1 libegl-mesa0 libgl1-mesa-dri" in message
    assert "MUJOCO_GL=osmesa" in message and "eglInitialize failed" in message


def test_real_backend_in_a_fresh_process_honours_mujoco_gl():
    import subprocess
    import sys

    code = "import os; from sim import SceneConfig, BinScene; print(os.environ['MUJOCO_GL'])"
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        env={**__import__("os").environ, "MUJOCO_GL": "egl"},
    )
    assert out.stdout.strip() == "egl"
