"""What the robot acts on is what it sees and senses: an episode ends when nothing is seen (not when the
simulation's bin is empty), and what it believes it picked comes from its gripper's sensors."""

from __future__ import annotations

import json

from binpick.tasks.campaign.summary import bin_picking_figures


def test_a_false_detection_over_the_table_is_left_out_and_the_belief_is_recorded(tmp_path):
    """The ghost (a segment over the table, no part under it) is never acted on: the depth under it is
    the known workcell (`sensed.covers_part`). Once the part is picked the robot sees nothing, and the
    episode ends there, not at its budget."""
    from binpick.tasks.campaign import CampaignConfig, run_campaign

    config = CampaignConfig.of(
        estimators=("oracle",),
        episodes=1,
        objects=1,
        max_attempts=6,
        segmenter="broken_segmenters:TruthAndAGhost",
        seed=2,
    )
    run_campaign(config, tmp_path / "run", workers=1, progress=False)
    rows = [json.loads(line) for line in (tmp_path / "run" / "episodes.jsonl").read_text().splitlines()]
    picked = [r for r in rows if r["is_success"]]
    assert len(picked) == 1 and picked[0]["believed_picked"], rows
    assert all(r["instance_id"] != 0 for r in rows), rows  # nothing was tried on the ghost
    assert rows[-1] is picked[0], rows  # then it saw nothing, and the episode ended


def test_the_summary_counts_how_often_the_robots_belief_was_wrong():
    base = {"episode": 0, "objects_in_bin": 3, "identity_correct": True}
    rows = [
        {**base, "attempt": 1, "is_success": True, "grasp_outcome": "success", "believed_picked": True},
        # a neighbour came up instead: the fingers held something, the robot believes it took its part
        {**base, "attempt": 2, "is_success": False, "grasp_outcome": "wrong_object", "believed_picked": True},
        {**base, "attempt": 3, "is_success": False, "grasp_outcome": "missed", "believed_picked": False},
        # lifted and held, but misidentified: the robot believes it took the part it named
        {
            **base,
            "attempt": 4,
            "is_success": False,
            "grasp_outcome": "success",
            "identity_correct": False,
            "believed_picked": True,
        },
    ]
    figures = bin_picking_figures(rows)
    assert figures["belief_wrong"] == 2 and figures["belief_wrong_rate"] == 0.5
