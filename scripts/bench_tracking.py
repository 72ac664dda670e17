"""Benchmark: how closely the arm follows the straight moves the planner checked. For every guarded move
of the oracle's picks (pre-grasp and approach, where the hand is near the bin and its neighbours) it
records, tick by tick, the TCP's distance from the planned straight line, and at the end of the move the
TCP's error to the goal (horizontal and vertical) and in orientation. The planner keeps the hand proxy
`PlannerConfig.min_clearance` from every obstacle at the planned poses: a deviation larger than that
margin near the bottom of the approach is clearance the plan did not have.

Run: .venv/bin/python scripts/bench_tracking.py [--split val] [--seed 93000] [--episodes 4] [--objects 5]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def trace_moves(controller, records: list[dict]) -> None:
    """Wrap this controller's `move` so each guarded move appends its tracking figures to `records`."""
    from binpick.tasks.grasping.ik import pose_error

    move, tick = controller.move, controller.tick

    def traced(goal, duration, gripper, check_collision=False):
        if not check_collision:
            return move(goal, duration, gripper, check_collision)
        line_start, line_end = controller.ik.tcp_pose()[:3, 3].copy(), goal[:3, 3]
        samples: list[tuple[float, float]] = []  # (distance from the line, distance left to the goal)

        def recording(q_arm, grip):
            tick(q_arm, grip)
            tcp = controller.tcp_pose()[:3, 3]
            segment = line_end - line_start
            s = np.clip(np.dot(tcp - line_start, segment) / max(float(segment @ segment), 1e-12), 0, 1)
            samples.append(
                (
                    float(np.linalg.norm(tcp - (line_start + s * segment))),
                    float(np.linalg.norm(tcp - line_end)),
                )
            )

        controller.tick = recording
        try:
            failed, why = move(goal, duration, gripper, check_collision)
        finally:
            controller.tick = tick
        off_line, to_goal = np.array(samples).T
        final = controller.tcp_pose()
        error = final[:3, 3] - goal[:3, 3]
        near = off_line[to_goal < 0.03]
        records.append(
            {
                "length_mm": float(np.linalg.norm(line_end - line_start) * 1000),
                "off_line_max_mm": float(off_line.max() * 1000),
                "off_line_last_30mm_max_mm": float(near.max() * 1000) if len(near) else None,
                "final_horizontal_mm": float(np.linalg.norm(error[:2]) * 1000),
                "final_vertical_mm": float(error[2] * 1000),
                "final_rotation_deg": float(np.degrees(pose_error(final, goal)[1])),
                "failed": str(failed) if failed else "",
            }
        )
        return failed, why

    controller.move = traced


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--split", default="val", help="object split of the bins (develop on val)")
    parser.add_argument("--seed", type=int, default=93000)
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--objects", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path("runs/bench_tracking.json"))
    args = parser.parse_args()

    from tqdm import tqdm

    from binpick.tasks.cell import PickCell, scene_seed
    from binpick.tasks.grasping.planner import PlannerConfig
    from binpick.tasks.grasping.policy import AttemptMemory, choose_detection
    from binpick.tasks.settings import PickSettings

    settings = PickSettings(split=args.split, objects=args.objects, segmenter="gt")
    cell = PickCell()  # the pick engine, driven directly
    estimator, segmenter = cell.estimator("oracle"), cell.segmenter("gt")
    records: list[dict] = []
    for episode in tqdm(range(args.episodes), desc="episodes", unit="ep"):
        cell.reset(settings, scene_seed(args.seed + episode), estimator, segmenter)
        trace_moves(cell.pick_attempt.controller, records)
        memory = AttemptMemory()
        while cell.detections:
            detections = cell.detections
            candidates = [k for k, d in enumerate(detections) if not memory.declined(d.mask)]
            if not candidates:
                break
            k = choose_detection(cell.last_observation.depth, cell.labels, candidates, memory)
            mask = detections[k].mask
            info = cell.act(k).as_row()
            memory.record(mask, bool(info.get("bin_unchanged")), cell.last_observation.depth)
            if cell.attempts >= cell.max_attempts:
                break
    cell.close()

    def percentiles(key: str) -> list[float]:
        values = [r[key] for r in records if r[key] is not None]
        return [round(float(v), 2) for v in np.percentile(values, [50, 90, 100])] if values else []

    summary = {
        "moves": len(records),
        "min_clearance_mm": PlannerConfig().min_clearance * 1000,
        **{
            key: percentiles(key)
            for key in (
                "off_line_max_mm",
                "off_line_last_30mm_max_mm",
                "final_horizontal_mm",
                "final_vertical_mm",
                "final_rotation_deg",
            )
        },
    }
    print(f"{len(records)} guarded moves (pre-grasp and approach) of the oracle's picks and pushes;")
    print("median / 90th percentile / max:")
    for key, value in summary.items():
        if isinstance(value, list):
            print(f"  {key}: {' / '.join(f'{v:g}' for v in value)}")
    print(f"  (the planner's margin: {summary['min_clearance_mm']:g} mm)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"summary": summary, "moves": records}, indent=1))


if __name__ == "__main__":
    main()
