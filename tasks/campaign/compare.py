"""Paired comparisons: is one estimator's grasp success really above another's on the same bins?

Every estimator of a campaign sees the same seeded bins, so the strongest comparison is a paired one:
the difference in success over the bins they share, with a 95 % interval from a bootstrap over those
bins (a bin's attempts stay together: picks in one bin are not independent of each other), and the
number of bins that would resolve a difference of a given size. Two run folders of one estimator
(before and after a change) compare the same way when they were run on the same bins (same seed and
settings); `binpick compare` prints the sentences, and every summary of two or more estimators holds
them.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from binpick.tasks.errors import CampaignError

RESAMPLES = 10_000
RESOLVE_POINTS = 0.05  # the difference `bins_to_resolve` is computed for


@dataclass(frozen=True)
class PairedComparison:
    """Candidate against baseline over the bins both were run on (rates as fractions)."""

    candidate: str
    baseline: str
    bins: int
    attempts: tuple[int, int]  # candidate's, baseline's
    candidate_rate: float
    baseline_rate: float
    difference: float
    low: float  # 95 % bootstrap interval of the difference
    high: float
    bins_to_resolve: int | None  # bins for a 95 % interval of about +-RESOLVE_POINTS; None: no spread

    @property
    def resolved(self) -> bool:
        """Whether the interval excludes no difference."""
        return self.low > 0 or self.high < 0

    def sentence(self) -> str:
        """The verdict as a user reads it."""
        verdict = (
            ("better" if self.difference > 0 else "worse") + " beyond the interval"
            if self.resolved
            else f"not resolved at {self.attempts[0]} / {self.attempts[1]} attempts"
        )
        need = (
            f"; about {self.bins_to_resolve} bins would resolve a {RESOLVE_POINTS * 100:.0f}-point difference"
            if self.bins_to_resolve
            else ""
        )
        return (
            f"{self.candidate} vs {self.baseline}: {self.difference * 100:+.1f} points "
            f"[{self.low * 100:+.1f}, {self.high * 100:+.1f}] over {self.bins} shared bins "
            f"({self.candidate_rate:.1%} vs {self.baseline_rate:.1%}); {verdict}{need}"
        )

    def as_dict(self) -> dict:
        return {**asdict(self), "resolved": self.resolved, "sentence": self.sentence()}


def per_bin(rows: list[dict]) -> dict[int, tuple[int, int]]:
    """episode -> (successes, pick attempts) of one estimator's rows (pushes are no pick attempts)."""
    from binpick.tasks.campaign.summary import is_push

    bins: dict[int, list[int]] = {}
    for row in rows:
        if is_push(row):
            continue
        counts = bins.setdefault(int(row["episode"]), [0, 0])
        counts[0] += bool(row.get("is_success"))
        counts[1] += 1
    return {episode: (s, n) for episode, (s, n) in bins.items()}


def compare_rows(
    candidate: list[dict],
    baseline: list[dict],
    names: tuple[str, str],
    resamples: int = RESAMPLES,
    seed: int = 0,
) -> PairedComparison:
    """The paired comparison of two estimators' rows over the episodes (bins) both have.

    Raises:
        CampaignError: no bin holds pick attempts of both.
    """
    a, b = per_bin(candidate), per_bin(baseline)
    shared = sorted(e for e in set(a) & set(b) if a[e][1] and b[e][1])
    if not shared:
        raise CampaignError(f"{names[0]} and {names[1]} share no bin with pick attempts of both")
    counts = np.array([[*a[e], *b[e]] for e in shared], dtype=np.float64)  # (bins, 4)
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(shared), size=(resamples, len(shared)))
    sampled = counts[picks].sum(axis=1)  # (resamples, 4)
    differences = sampled[:, 0] / sampled[:, 1] - sampled[:, 2] / sampled[:, 3]
    total = counts.sum(axis=0)
    per_bin_difference = counts[:, 0] / counts[:, 1] - counts[:, 2] / counts[:, 3]
    spread = float(np.std(per_bin_difference, ddof=1)) if len(shared) > 1 else 0.0
    return PairedComparison(
        candidate=names[0],
        baseline=names[1],
        bins=len(shared),
        attempts=(int(total[1]), int(total[3])),
        candidate_rate=float(total[0] / total[1]),
        baseline_rate=float(total[2] / total[3]),
        difference=float(total[0] / total[1] - total[2] / total[3]),
        low=float(np.percentile(differences, 2.5)),
        high=float(np.percentile(differences, 97.5)),
        bins_to_resolve=math.ceil((1.96 * spread / RESOLVE_POINTS) ** 2) if spread > 0 else None,
    )


def compare_estimators(
    rows_by_estimator: dict[str, list[dict]], baseline: str | None = None
) -> list[PairedComparison]:
    """Every estimator against `baseline` (default: every pair, in the order given)."""
    names = list(rows_by_estimator)
    if baseline is not None and baseline not in rows_by_estimator:
        raise CampaignError(f"no estimator '{baseline}' in this run; it has {names}")
    pairs = (
        [(name, baseline) for name in names if name != baseline]
        if baseline is not None
        else [(names[i], names[j]) for i in range(len(names)) for j in range(i + 1, len(names))]
    )
    found = []
    for candidate, other in pairs:
        try:
            found.append(
                compare_rows(rows_by_estimator[candidate], rows_by_estimator[other], (candidate, other))
            )
        except CampaignError:
            continue  # no shared bin with attempts: nothing to say
    return found


def rows_by_estimator(folder: Path) -> dict[str, list[dict]]:
    """A run folder's rows of complete episodes, by estimator.

    Raises:
        CampaignError: the folder holds no episodes file.
    """
    from binpick.tasks.campaign.store import EPISODES_FILE, complete_episodes, read_rows

    if not (folder / EPISODES_FILE).exists():
        raise CampaignError(f"{folder} holds no {EPISODES_FILE}: not a campaign run folder")
    grouped: dict[str, list[dict]] = {}
    for (estimator, _), rows in sorted(complete_episodes(read_rows(folder / EPISODES_FILE)).items()):
        grouped.setdefault(estimator, []).extend(rows)
    return grouped


def compare_folders(before: Path, after: Path, estimator: str | None = None) -> PairedComparison:
    """One estimator in two run folders (after against before), paired by bin: both must have been run
    on the same bins (the same seed and bin settings).

    Raises:
        CampaignError: the folders were not run on the same bins, or the estimator is not in both.
    """
    from binpick.tasks.campaign.config import CampaignConfig

    first, second = CampaignConfig.read(before), CampaignConfig.read(after)
    same_bins = ("seed", "objects", "split", "catalogue", "object_names", "bin")
    mine, theirs = first.as_dict(), second.as_dict()  # (the settings at one level)
    changed = [k for k in same_bins if mine[k] != theirs[k]]
    if changed:
        raise CampaignError(
            f"{before} and {after} were not run on the same bins ({', '.join(changed)} differ): no paired comparison"
        )
    rows_before, rows_after = rows_by_estimator(before), rows_by_estimator(after)
    common = [name for name in rows_after if name in rows_before]
    name = estimator or (common[0] if len(common) == 1 else None)
    if name is None or name not in common:
        raise CampaignError(f"name the estimator to compare with --estimator: the folders share {common}")
    return compare_rows(
        rows_after[name], rows_before[name], (f"{name} ({after.name})", f"{name} ({before.name})")
    )


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "compare",
        help="paired comparison of grasp success: estimators of one run, or one estimator in two runs",
        description="With one run folder: each estimator against --baseline (default: every pair) over "
        "the bins they share, with a 95 % bootstrap interval over bins. With two run folders (before, "
        "after) run on the same bins: one estimator's change.",
    )
    parser.add_argument("runs", nargs="+", type=Path, help="a run folder, or two: before and after")
    parser.add_argument("--baseline", default=None, help="with one run: the estimator to compare against")
    parser.add_argument("--estimator", default=None, help="with two runs: the estimator in both")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if len(args.runs) > 2:
        raise CampaignError("give one run folder, or two (before and after)")
    if len(args.runs) == 2:
        print(compare_folders(args.runs[0], args.runs[1], args.estimator).sentence())
        return 0
    comparisons = compare_estimators(rows_by_estimator(args.runs[0]), args.baseline)
    if not comparisons:
        raise CampaignError(f"{args.runs[0]}: fewer than two estimators with pick attempts in shared bins")
    for comparison in comparisons:
        print(comparison.sentence())
    return 0
