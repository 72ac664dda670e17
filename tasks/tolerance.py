"""`binpick tolerance`: how accurate must perception be, per part? For each part, seeded bins of copies
of it are picked with the true pose perturbed (`oracle-noisy`) by growing rotation errors, translation
errors, and both together; the answer is the largest error at which grasp success stays at or above
the target (90 %), with its interval, as a table, a plot and a report.html. The objects are found with
the `gt` segmenter: the sweep measures what pose error the grasp stack tolerates, nothing else."""

from __future__ import annotations

import argparse
import html
import json
from dataclasses import dataclass
from pathlib import Path

from binpick.tasks.campaign.atomic import write_atomically, write_text_atomically

AXES = ("rotation", "translation", "both")
DEFAULT_ROTATION_DEG = (0.0, 5.0, 10.0, 20.0, 40.0)
DEFAULT_TRANSLATION_MM = (0.0, 2.5, 5.0, 10.0, 20.0)


@dataclass(frozen=True)
class Level:
    axis: str
    rotation_deg: float
    translation_mm: float

    @property
    def spec(self) -> str:
        return f"oracle-noisy?rotation_deg={self.rotation_deg:g}&translation_mm={self.translation_mm:g}"

    @property
    def label(self) -> str:
        if self.axis == "rotation":
            return f"{self.rotation_deg:g} deg"
        if self.axis == "translation":
            return f"{self.translation_mm:g} mm"
        return f"{self.rotation_deg:g} deg + {self.translation_mm:g} mm"


def levels(
    axes: tuple[str, ...], rotations: tuple[float, ...], translations: tuple[float, ...]
) -> list[Level]:
    """The sweep: each axis alone from zero, and both together level by level."""
    if len(rotations) != len(translations):
        raise ValueError("give as many rotation as translation levels (they pair up for 'both')")
    found: list[Level] = []
    for axis in axes:
        for r, t in zip(rotations, translations, strict=True):
            level = Level(axis, r if axis != "translation" else 0.0, t if axis != "rotation" else 0.0)
            found.append(level)
    return found


def tolerated(rates: list[tuple[Level, dict]], target: float) -> dict:
    """The largest level at which success, and at every smaller level, is at least `target`."""
    best = None
    for level, figures in rates:
        if figures["success_rate"] < target:
            break
        best = (level, figures)
    if best is None:
        return {
            "level": None,
            "label": "none",
            "success_rate": rates[0][1]["success_rate"] if rates else None,
        }
    level, figures = best
    return {
        "level": {"rotation_deg": level.rotation_deg, "translation_mm": level.translation_mm},
        "label": level.label,
        "success_rate": figures["success_rate"],
        "success_ci95": figures["success_ci95"],
        "attempts": figures["attempts"],
        "last_level": level is rates[-1][0],
    }


def sweep_part(part: str, args: argparse.Namespace, sweep: list[Level]) -> dict:
    """One part's campaign over every level (all levels see the same bins)."""
    from binpick.tasks.campaign import CampaignConfig, run_campaign

    specs = list(dict.fromkeys(level.spec for level in sweep))
    config = CampaignConfig.of(
        estimators=tuple(specs),
        episodes=args.episodes,
        seed=args.seed,
        objects=args.objects,
        split=args.split,
        catalogue=args.catalogue,
        object_names=(part,) * args.objects,
        bin=args.bin,
        segmenter="gt",
        overlay_episodes=0,
    )
    folder = args.out / part
    result = run_campaign(
        config, folder, workers=args.workers, resume=(folder / "config.json").exists(), progress=True
    )
    by_spec = result.summary["estimators"]
    answer = {}
    for axis in args.axes:
        rates = [(level, by_spec[level.spec]) for level in sweep if level.axis == axis]
        answer[axis] = {
            "levels": [
                {
                    "label": level.label,
                    "rotation_deg": level.rotation_deg,
                    "translation_mm": level.translation_mm,
                    "success_rate": f["success_rate"],
                    "success_ci95": f["success_ci95"],
                    "attempts": f["attempts"],
                }
                for level, f in rates
            ],
            "tolerated": tolerated(rates, args.target),
        }
    return answer


def _parts(args: argparse.Namespace) -> list[str]:
    """The parts to sweep; each names its campaign's folder under --out, so each is a safe name."""
    from binpick.objects.catalogue import SAFE_NAME
    from binpick.tasks.errors import CampaignError

    if args.parts:
        parts = [p.strip() for p in args.parts.split(",") if p.strip()]
        unsafe = [p for p in parts if not SAFE_NAME.fullmatch(p)]
        if unsafe:
            raise CampaignError(
                f"--parts {unsafe}: a part name is letters, digits, _ - . (not starting with a dot); each "
                "names a folder under --out"
            )
        return parts
    if args.catalogue:
        from binpick.objects.catalogue import load_catalogue

        return load_catalogue(args.catalogue).names
    from binpick.objects.library import split_names

    return split_names(args.split, pickable_only=True)


def write_outputs(out: Path, results: dict, target: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    write_text_atomically(out / "tolerance.json", json.dumps(results, indent=1) + "\n")
    axes = list(next(iter(results.values())))
    lines = [
        "| part | " + " | ".join(f"largest {a} error with >= {target:.0%} success" for a in axes) + " |",
        "|---|" + "---|" * len(axes),
    ]
    for part, answer in results.items():
        cells = []
        for axis in axes:
            t = answer[axis]["tolerated"]
            if t["level"] is None:
                cells.append(f"none ({_pct(t['success_rate'])} at zero error)")
            else:
                low, high = t["success_ci95"]
                more = " or more" if t["last_level"] else ""
                cells.append(f"{t['label']}{more} ({_pct(t['success_rate'])}, {_pct(low)}-{_pct(high)})")
        lines.append(f"| {part} | " + " | ".join(cells) + " |")
    table = "\n".join(lines)
    write_text_atomically(out / "tolerance.md", table + "\n")
    figure, panels = plt.subplots(1, len(axes), figsize=(5 * len(axes), 4), squeeze=False)
    for panel, axis in zip(panels[0], axes, strict=True):
        for part, answer in results.items():
            levels_ = answer[axis]["levels"]
            x = [lv["rotation_deg"] if axis != "translation" else lv["translation_mm"] for lv in levels_]
            y = [lv["success_rate"] for lv in levels_]
            low = [lv["success_ci95"][0] for lv in levels_]
            high = [lv["success_ci95"][1] for lv in levels_]
            panel.plot(x, y, marker="o", label=part)
            panel.fill_between(x, low, high, alpha=0.15)
        panel.axhline(target, color="grey", linestyle="--", linewidth=1)
        panel.set_xlabel(
            {
                "rotation": "rotation error (deg)",
                "translation": "translation error (mm)",
                "both": "rotation error (deg), with translation",
            }[axis]
        )
        panel.set_ylabel("grasp success")
        panel.set_ylim(0, 1.02)
        panel.set_title(axis)
        panel.legend(fontsize=7)
    figure.tight_layout()
    write_atomically(out / "tolerance.png", lambda tmp: figure.savefig(tmp, dpi=110))
    plt.close(figure)
    rows = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c.strip())}</td>" for c in line.strip("|").split("|")) + "</tr>"
        for line in lines[2:]
    )
    head = "".join(f"<th>{html.escape(c.strip())}</th>" for c in lines[0].strip("|").split("|"))
    write_text_atomically(
        out / "report.html",
        "<!doctype html><html><head><meta charset='utf-8'><title>binpick tolerance</title></head><body>"
        "<h1>How accurate must perception be?</h1><p>Grasp success with the true pose perturbed by "
        "<code>oracle-noisy</code> (objects found by the <code>gt</code> segmenter: ground truth, so only the "
        f"pose error varies), target {target:.0%}. Per-part campaigns: the part folders.</p>"
        f"<table border='1' cellpadding='4'><tr>{head}</tr>{rows}</table><img src='tolerance.png'></body></html>\n",
    )


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f} %"


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "tolerance",
        help="per part: the largest pose error at which grasp success stays >= 90 %% (rotation, translation, both)",
        description=__doc__,
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--catalogue", default=None, help="your parts (mesh folder, .toml/.json, bop:DIR)")
    parser.add_argument("--split", default="test", help="or the parts of a split (when no --catalogue)")
    parser.add_argument("--bin", default="tray", help="the bin preset: tray or tote")
    parser.add_argument("--parts", default=None, help="comma-separated part names (default: all of them)")
    parser.add_argument("--objects", type=int, default=3, help="copies of the part per bin")
    parser.add_argument("--episodes", type=int, default=4, help="seeded bins per level")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rotation-deg", default=",".join(f"{x:g}" for x in DEFAULT_ROTATION_DEG))
    parser.add_argument("--translation-mm", default=",".join(f"{x:g}" for x in DEFAULT_TRANSLATION_MM))
    parser.add_argument("--axes", default=",".join(AXES), help=f"some of {','.join(AXES)}")
    parser.add_argument("--target", type=float, default=0.9, help="the grasp success to stay at or above")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, required=True, help="folder: one campaign per part, tolerance.*")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from binpick.tasks.errors import CampaignError

    args.axes = tuple(a.strip() for a in args.axes.split(",") if a.strip())
    unknown = set(args.axes) - set(AXES)
    if unknown:
        raise CampaignError(f"unknown axes {sorted(unknown)}; expected some of {AXES}")
    rotations = tuple(float(x) for x in args.rotation_deg.split(","))
    translations = tuple(float(x) for x in args.translation_mm.split(","))
    try:
        sweep = levels(args.axes, rotations, translations)
    except ValueError as error:
        raise CampaignError(str(error)) from None
    args.out.mkdir(parents=True, exist_ok=True)
    results = {part: sweep_part(part, args, sweep) for part in _parts(args)}
    write_outputs(args.out, results, args.target)
    print((args.out / "tolerance.md").read_text())
    print(f"report: {args.out / 'report.html'}")
    return 0
