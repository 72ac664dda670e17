"""Benchmark: MatchU training step time and loss in fp32 and under bf16 autocast on this CPU, from the
same initial weights on the same batches of rendered training-split samples.

Run: .venv/bin/python scripts/bench_matchu_precision.py [--steps 60] [--threads 2]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument(
        "--scenes", type=int, default=12, help="rendered training scenes to draw batches from"
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    from binpick.perception.matchu.batch import collate
    from binpick.perception.matchu.data import DataConfig, render_scene_samples
    from binpick.perception.matchu.inputs import InputConfig
    from binpick.perception.matchu.network import MatchUNet, NetworkConfig
    from binpick.perception.matchu.train import TrainConfig, TrainState, train_step

    samples = [
        s
        for seed in range(args.scenes)
        for s in render_scene_samples(70_000 + seed, DataConfig(), InputConfig())
    ]
    rng = np.random.default_rng(0)
    batches = [rng.choice(len(samples), 4, replace=False) for _ in range(args.steps)]
    torch.manual_seed(0)
    initial = MatchUNet(NetworkConfig()).state_dict()
    results = {}
    for precision in ("fp32", "bf16"):
        torch.manual_seed(0)
        net = MatchUNet(NetworkConfig())
        net.load_state_dict(initial)
        config = TrainConfig(precision=precision, steps=args.steps)
        state = TrainState(net, torch.optim.AdamW(net.parameters(), lr=config.learning_rate))
        times, losses = [], []
        for chosen in batches:
            batch = collate([samples[i].inputs for i in chosen], [samples[i].T_cam_obj for i in chosen])
            start = time.perf_counter()
            out = train_step(state, config, batch)
            times.append(time.perf_counter() - start)
            losses.append(float(out["loss"]))
        tail = losses[len(losses) // 2 :]
        results[precision] = (statistics.median(times[2:]), statistics.mean(tail))
        print(
            f"{precision}: median step {results[precision][0]:.3f} s, mean loss of the last half {results[precision][1]:.4f}"
        )
    speed = results["fp32"][0] / results["bf16"][0]
    print(f"bf16 speed-up {speed:.2f}x; loss difference {results['bf16'][1] - results['fp32'][1]:+.4f}")


if __name__ == "__main__":
    main()
