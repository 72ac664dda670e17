"""Benchmark: scene build + settle, one RGB-D + mask capture, and physics speed with the arm.

Run: .venv/bin/python scripts/bench_sim.py [--objects 6] [--seeds 3]
Objects are loaded (and cached) before timing, so the figures are for the simulator itself.
"""

from __future__ import annotations

import argparse
import statistics
import time


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--objects", type=int, default=6)
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args()

    import mujoco

    from binpick.sim import BinScene, SceneConfig  # before mujoco: sim selects the headless GL backend

    config = SceneConfig(num_objects=args.objects, split="test")
    BinScene(config, seed=0).close()  # warm the object caches
    builds, captures, clean_captures, physics = [], [], [], []
    for seed in range(args.seeds):
        start = time.perf_counter()
        scene = BinScene(config, seed=seed)
        builds.append(time.perf_counter() - start)
        scene.capture(visibility=False)  # first frame uploads textures
        for _ in range(3):
            start = time.perf_counter()
            scene.capture(visibility=False)
            captures.append(time.perf_counter() - start)
            start = time.perf_counter()
            scene.capture(visibility=False, noise=False)
            clean_captures.append(time.perf_counter() - start)
        steps = 1000
        start = time.perf_counter()
        mujoco.mj_step(scene.model, scene.data, nstep=steps)
        physics.append((time.perf_counter() - start) / (steps * scene.model.opt.timestep))
        scene.close()
    print(f"build + settle, {args.objects} objects: median {statistics.median(builds):.2f} s (target < 3 s)")
    print(
        f"capture rgb + depth + mask 640x480, with noise: median {statistics.median(captures) * 1000:.0f} ms"
    )
    print(
        f"capture without noise: median {statistics.median(clean_captures) * 1000:.0f} ms (target < 200 ms)"
    )
    print(f"physics with the arm: {statistics.median(physics):.3f} s wall per s simulated")


if __name__ == "__main__":
    main()
