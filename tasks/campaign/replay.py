"""`binpick replay RUN --episode E --attempt A`: re-run one episode of a run folder from its seed and
save a clip of one attempt (the viewer camera, the planned grasp drawn). The run is seeded, so the
replay makes the same motion; the command says whether the replayed row matches the stored one (on
another machine or package set it may not: the run's provenance names the one it came from)."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from binpick.tasks.errors import CampaignError


def replay(
    folder: Path, episode: int, attempt: int, estimator: str | None = None, out: Path | None = None
) -> tuple[Path, dict, dict | None]:
    """Replay `attempt` of `episode`; returns (the clip's path, the replayed row, the stored row).

    Raises:
        CampaignError: not a run folder, no such estimator, or the episode had no such attempt.
    """
    from binpick.tasks.campaign.compare import rows_by_estimator
    from binpick.tasks.campaign.config import CampaignConfig
    from binpick.tasks.campaign.episode import ClipRequest, close_cells, run_episode

    config = CampaignConfig.read(folder)
    names = list(config.estimators)
    name = estimator or (names[0] if len(names) == 1 else None)
    if name is None or name not in names:
        raise CampaignError(f"name the estimator to replay with --estimator: the run has {names}")
    if not 0 <= episode < config.episodes:
        raise CampaignError(f"the run has episodes 0 to {config.episodes - 1}, not {episode}")
    stored_rows = [r for r in rows_by_estimator(folder).get(name, []) if r["episode"] == episode]
    stored = next((r for r in stored_rows if r["attempt"] == attempt), None)
    request = ClipRequest(folder, frozenset({attempt}), subfolder="replays")
    try:
        rows = run_episode(config, name, episode, out=None, clips=request)
    finally:
        close_cells()
    replayed = next((r for r in rows if r["attempt"] == attempt), None)
    if replayed is None or "clip" not in replayed:
        raise CampaignError(
            f"episode {episode} of {name} replayed {len(rows)} attempts, not {attempt}"
            + (f" (the stored run has {len(stored_rows)})" if stored_rows else "")
        )
    clip = folder / replayed["clip"]
    if out is not None:
        shutil.copyfile(clip, out)
        clip = out
    return clip, replayed, stored


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "replay",
        help="re-run one attempt of a run folder from its seed and save a clip of it",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("run", type=Path, help="a campaign run folder (binpick eval --out)")
    parser.add_argument("--episode", type=int, required=True, help="the episode (bin) number, from 0")
    parser.add_argument("--attempt", type=int, required=True, help="the attempt in it, from 1")
    parser.add_argument("--estimator", default=None, help="the estimator (needed when the run has several)")
    parser.add_argument(
        "--out", type=Path, default=None, help="also copy the clip here (default: RUN/replays/)"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from binpick.tasks.campaign.episode import seeded_fields

    clip, replayed, stored = replay(args.run, args.episode, args.attempt, args.estimator, args.out)
    print(f"clip: {clip}")
    print(f"replayed: {replayed['reason']} ({replayed.get('object') or '?'}) {replayed.get('detail', '')}")
    if stored is None:
        print("the run folder holds no row for this attempt (an episode not finished yet)")
        return 0
    ignored = ("clip", "overlay", "attempts_in_episode", "set_aside")
    stored, replayed = seeded_fields(stored, ignored), seeded_fields(replayed, ignored)
    differ = sorted(k for k in set(stored) | set(replayed) if stored.get(k) != replayed.get(k))
    if differ:
        print(f"differs from the stored row in {', '.join(differ)} (another machine or package set?)")
        return 1
    print("the same as the stored row")
    return 0
