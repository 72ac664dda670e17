"""Benchmark: loading shipped objects with convex decomposition and grasps, cold and cached.

Run: .venv/bin/python scripts/bench_objects.py [--objects ketchup,milk,black_bowl]
Cold loads use an empty temporary cache; cached loads re-create the model from the disk cache.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

from binpick.tasks.grasping.jaw_grasps import jaw_grasps


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--objects", default="ketchup,milk,tomato_sauce,black_bowl,proc-4")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    os.environ["BINPICK_CACHE_DIR"] = tempfile.mkdtemp(prefix="binpick-bench-")
    from binpick.objects import library

    print(f"{'object':16s} {'faces':>7s} {'parts':>5s} {'grasps':>6s} {'cold s':>7s} {'cached s':>8s}")
    cold_all, warm_all = [], []
    for name in args.objects.split(","):
        library._load_cached.cache_clear()
        start = time.perf_counter()
        model = library.load_object(name)
        parts, grasps = model.collision_parts, jaw_grasps(model)
        cold = time.perf_counter() - start
        warm = []
        for _ in range(args.repeats):
            library._load_cached.cache_clear()
            start = time.perf_counter()
            again = library.load_object(name)
            _ = again.collision_parts, jaw_grasps(again)
            warm.append(time.perf_counter() - start)
        cold_all.append(cold)
        warm_all.append(statistics.median(warm))
        print(
            f"{name:16s} {len(model.faces):7d} {len(parts):5d} {len(grasps):6d} {cold:7.2f} {statistics.median(warm):8.3f}"
        )
    print(
        f"max cold load {max(cold_all):.2f} s (target < 5 s); max cached load {max(warm_all):.3f} s (target < 0.2 s)"
    )


if __name__ == "__main__":
    main()
