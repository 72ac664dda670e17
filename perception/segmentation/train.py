"""`binpick segmenter train`: render frames of training-split bins, train the segmentation network,
validate on bins of validation-split objects (AP50, mean IoU), checkpoint and resume. Seeded; the log
records frames seen and wall time; the weights that validate best are kept apart as `best.pt`."""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F
from tqdm import tqdm

from binpick.perception.checkpoint_file import read_checkpoint
from binpick.perception.segmentation.data import Frame, SegDataConfig, load_frames, render_shards, shard_path
from binpick.perception.segmentation.grouping import GroupingConfig, group
from binpick.perception.segmentation.inputs import network_input
from binpick.perception.segmentation.metrics import match_image, summarise
from binpick.perception.segmentation.network import SegNet, SegNetConfig

VALIDATION_SEED_BASE = 950_000  # validation bins: validation-split objects, seeds never used for training
CENTRE_SIGMA = 4.0  # pixels at network resolution
MIN_INSTANCE_PIXELS = 10  # instances smaller than this get no centre (they are still foreground)


@dataclass
class SegTrainConfig:
    seed: int = 0
    train_scenes: int = 1500
    val_scenes: int = 30
    val_split: str = "val"
    batch_size: int = 8
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    steps: int = 6000
    max_hours: float | None = None
    precision: str = "fp32"  # bf16 autocast measured slower for this convolutional net on this CPU
    crop: tuple[int, int] | None = (160, 224)  # training crops at network resolution (multiples of 32)
    log_every: int = 25
    validate_every: int = 250
    checkpoint_every: int = 100
    start_after_scenes: int | None = 200
    reload_every: int = 200
    threads: int | None = None
    loss_weights: dict = field(default_factory=lambda: {"foreground": 1.0, "centre": 1.0, "offset": 0.1})
    network: SegNetConfig = field(default_factory=SegNetConfig)
    data: SegDataConfig = field(default_factory=SegDataConfig)
    grouping: GroupingConfig = field(default_factory=GroupingConfig)

    @classmethod
    def from_json(cls, path: Path) -> SegTrainConfig:
        from binpick.perception.config_json import config_from_json

        return config_from_json(
            cls, path, {"network": SegNetConfig, "data": SegDataConfig, "grouping": GroupingConfig}
        )

    def to_dict(self) -> dict:
        return asdict(self)


# ---- targets --------------------------------------------------------------------------------------
def targets(mask: np.ndarray) -> dict[str, np.ndarray]:
    """Foreground, centre heatmap (a Gaussian at each instance's mask centroid) and offsets to it."""
    h, w = mask.shape
    heat = np.zeros((h, w), np.float32)
    offset = np.zeros((2, h, w), np.float32)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    for instance_id in np.unique(mask):
        if instance_id == 0:
            continue
        member = mask == instance_id
        if member.sum() < MIN_INSTANCE_PIXELS:
            continue
        cy, cx = ys[member].mean(), xs[member].mean()
        ry, rx = round(float(cy)), round(float(cx))
        y0, y1 = max(0, ry - 12), min(h, ry + 13)
        x0, x1 = max(0, rx - 12), min(w, rx + 13)
        patch = np.exp(-((ys[y0:y1, x0:x1] - ry) ** 2 + (xs[y0:y1, x0:x1] - rx) ** 2) / (2 * CENTRE_SIGMA**2))
        heat[y0:y1, x0:x1] = np.maximum(heat[y0:y1, x0:x1], patch)
        offset[0][member] = cx - xs[member]
        offset[1][member] = cy - ys[member]
    return {"foreground": (mask > 0).astype(np.float32), "centre": heat, "offset": offset}


def augment(frame: Frame, rng: np.random.Generator, crop: tuple[int, int] | None = None) -> Frame:
    """A random crop (same scale: the network learns objects at the size it will see them), flips and
    colour gain. K is moved with the crop; flips keep it, the principal point being near the centre."""
    rgb, depth, mask, K = frame.rgb, frame.depth, frame.mask, frame.K
    if crop is not None:
        h, w = depth.shape
        y0, x0 = int(rng.integers(0, h - crop[0] + 1)), int(rng.integers(0, w - crop[1] + 1))
        rgb, depth, mask = (a[y0 : y0 + crop[0], x0 : x0 + crop[1]] for a in (rgb, depth, mask))
        K = K.copy()
        K[0, 2] -= x0
        K[1, 2] -= y0
    if rng.random() < 0.5:
        rgb, depth, mask = rgb[:, ::-1], depth[:, ::-1], mask[:, ::-1]
    if rng.random() < 0.5:
        rgb, depth, mask = rgb[::-1], depth[::-1], mask[::-1]
    gain = rng.uniform(0.75, 1.25) * rng.uniform(0.9, 1.1, 3)
    rgb = np.clip(rgb.astype(np.float32) * gain, 0, 255).astype(np.uint8)
    return Frame(np.ascontiguousarray(rgb), np.ascontiguousarray(depth), np.ascontiguousarray(mask), K)


def batch(frames: list[Frame]) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    inputs = np.stack([network_input(f.rgb, f.depth, f.K) for f in frames])
    per = [targets(f.mask) for f in frames]
    stacked = {key: torch.from_numpy(np.stack([t[key] for t in per])) for key in per[0]}
    return torch.from_numpy(inputs), stacked


def segmentation_loss(
    out: dict[str, torch.Tensor], target: dict[str, torch.Tensor], weights: dict[str, float]
) -> dict[str, torch.Tensor]:
    """BCE on the foreground, CenterNet's penalty-reduced focal loss on the centre heatmap, L1 on the
    offsets of foreground pixels (in pixels / 8)."""
    fg_loss = F.binary_cross_entropy_with_logits(out["foreground"], target["foreground"])
    heat = target["centre"]
    p = torch.sigmoid(out["centre"]).clamp(1e-4, 1 - 1e-4)
    positive = heat > 0.999
    n_pos = positive.sum().clamp(min=1)
    pos_term = ((1 - p) ** 2 * torch.log(p))[positive].sum()
    neg_term = ((1 - heat) ** 4 * p**2 * torch.log(1 - p))[~positive].sum()
    centre_loss = -(pos_term + neg_term) / n_pos
    fg = target["foreground"] > 0.5
    diff = (out["offset"] - target["offset"]).abs().sum(1)[fg]
    offset_loss = diff.mean() / 8.0 if diff.numel() else out["offset"].sum() * 0.0
    total = (
        weights["foreground"] * fg_loss + weights["centre"] * centre_loss + weights["offset"] * offset_loss
    )
    return {"loss": total, "foreground": fg_loss, "centre": centre_loss, "offset": offset_loss}


# ---- validation -----------------------------------------------------------------------------------
@torch.no_grad()
def validate(net: SegNet, frames: list[Frame], grouping: GroupingConfig, precision: str) -> dict:
    net.eval()
    matches = []
    for frame in frames:
        x = torch.from_numpy(network_input(frame.rgb, frame.depth, frame.K))[None]
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16"):
            out = net(x)
        instances = group(out["foreground"][0], out["centre"][0], out["offset"][0], grouping)
        masks = [instances.labels == k + 1 for k in range(len(instances.scores))]
        required = {int(i) for i in np.nonzero(frame.visib >= 0.1)[0]} if frame.visib is not None else set()
        matches.append(match_image(masks, instances.scores, frame.mask, required))
    net.train()
    return summarise(matches).as_dict()


# ---- the loop -------------------------------------------------------------------------------------
def _train_paths(out: Path, config: SegTrainConfig) -> list[Path]:
    return [
        shard_path(out / "cache" / "train", config.seed * 1_000_000 + k) for k in range(config.train_scenes)
    ]


def render_only(config: SegTrainConfig, out: Path) -> None:
    """Render the training frames, last seed first (a training run beside this renders from the first)."""
    check_config(config)
    seeds = [config.seed * 1_000_000 + k for k in range(config.train_scenes)]
    render_shards(out / "cache" / "train", seeds[::-1], config.data, desc="segmenter training scenes")


def _validation_frames(config: SegTrainConfig, out: Path) -> list[Frame]:
    from dataclasses import replace

    data = replace(config.data, split=config.val_split)
    folder = out / "cache" / f"val_{config.val_split}"
    seeds = [VALIDATION_SEED_BASE + k for k in range(config.val_scenes)]
    render_shards(folder, seeds, data, desc="segmenter validation scenes", visibility=True)
    return load_frames([shard_path(folder, s) for s in seeds])


def save_segmenter(path: Path, net: SegNet, config: SegTrainConfig, extra: dict | None = None) -> None:
    payload = {
        "state_dict": net.state_dict(),
        "network": asdict(net.config),
        "grouping": asdict(config.grouping),
        "stride": config.data.stride,
        **(extra or {}),
    }
    tmp = path.with_suffix(".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)


def check_config(config: SegTrainConfig) -> None:
    """Refuse settings that would train or select models on test (or held-out) objects."""
    if config.data.split == "test" or config.val_split == "test":
        raise ValueError("the segmenter never trains or selects models on the test split")
    from binpick.sim.config import BinConfig

    BinConfig.presets(config.data.bin)  # a ValueError names the presets
    if config.data.catalogue is not None:
        from binpick.objects.catalogue import refuse_held_out_parts

        refuse_held_out_parts(config.data.catalogue, "segmenter training")


def train(config: SegTrainConfig, out: Path, init_weights: Path | None = None) -> Path:
    """Train (resuming from `out/checkpoint.pt` if there, else starting from `init_weights` when given,
    e.g. the shipped segmenter.pt to fine-tune it for another bin); returns the path of the best
    weights."""
    check_config(config)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(config.to_dict(), indent=2))
    if config.threads:
        torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    paths = _train_paths(out, config)
    first = paths[: config.start_after_scenes or len(paths)]
    seeds = [config.seed * 1_000_000 + k for k in range(len(first))]
    render_shards(out / "cache" / "train", seeds, config.data, desc="segmenter training scenes")
    val_frames = _validation_frames(config, out)
    net = SegNet(config.network)
    optimiser = torch.optim.AdamW(net.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    schedule = torch.optim.lr_scheduler.OneCycleLR(
        optimiser, max_lr=config.learning_rate, total_steps=config.steps, pct_start=0.05
    )
    step, best, elapsed_before = 0, -1.0, 0.0
    resume = out / "checkpoint.pt"
    if resume.exists():
        state = read_checkpoint(
            resume, "segmenter training checkpoint", ("state_dict", "optimiser", "schedule")
        )
        net.load_state_dict(state["state_dict"])
        optimiser.load_state_dict(state["optimiser"])
        schedule.load_state_dict(state["schedule"])
        step, best, elapsed_before = state["step"], state["best"], state["elapsed"]
        rng = np.random.default_rng([config.seed, step])
    elif init_weights is not None:
        initial = read_checkpoint(init_weights, "segmenter checkpoint", ("network", "state_dict"))
        if initial.get("network") != asdict(net.config):
            raise ValueError(
                f"{init_weights}: its network {initial.get('network')} is not this config's "
                f"{asdict(net.config)}"
            )
        net.load_state_dict(initial["state_dict"])
        print(f"initial weights from {init_weights}")
    log = open(out / "train_log.jsonl", "a")
    if step == 0 and init_weights is not None and not resume.exists():
        # the weights to beat: a fine-tune keeps best.pt only where it scores above its start
        scores = validate(net, val_frames, config.grouping, config.precision)
        log.write(
            json.dumps(
                {"step": 0, "frames_seen": 0, "elapsed_s": 0.0, **{f"val_{k}": v for k, v in scores.items()}}
            )
            + "\n"
        )
        log.flush()
        best = scores["ap50"]
        save_segmenter(out / "best.pt", net, config, {"step": 0, "val": scores, "initial": str(init_weights)})
        print(f"initial weights: validation AP50 {best:.3f}")
    frames = load_frames([p for p in paths if p.exists()])
    start = time.time()
    progress = tqdm(total=config.steps, initial=step, desc="segmenter", unit="step")
    net.train()
    while step < config.steps:
        if step % config.reload_every == 0:
            frames = load_frames([p for p in paths if p.exists()])
        crop = tuple(config.crop) if config.crop else None
        chosen = [
            augment(frames[int(i)], rng, crop) for i in rng.integers(len(frames), size=config.batch_size)
        ]
        x, target = batch(chosen)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=config.precision == "bf16"):
            out_heads = net(x)
        losses = segmentation_loss(out_heads, target, config.loss_weights)
        optimiser.zero_grad()
        losses["loss"].backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 5.0)
        optimiser.step()
        schedule.step()
        step += 1
        progress.update(1)
        elapsed = elapsed_before + time.time() - start
        if step % config.log_every == 0:
            row = {"step": step, "frames_seen": step * config.batch_size, "train_frames": len(frames)}
            row.update({k: float(v.detach()) for k, v in losses.items()})
            row.update({"lr": schedule.get_last_lr()[0], "elapsed_s": elapsed})
            log.write(json.dumps(row) + "\n")
            log.flush()
            progress.set_postfix(loss=f"{float(losses['loss']):.3f}")
        done = step >= config.steps or (config.max_hours is not None and elapsed > config.max_hours * 3600)
        if step % config.validate_every == 0 or done:
            scores = validate(net, val_frames, config.grouping, config.precision)
            log.write(
                json.dumps(
                    {
                        "step": step,
                        "frames_seen": step * config.batch_size,
                        "elapsed_s": elapsed,
                        **{f"val_{k}": v for k, v in scores.items()},
                    }
                )
                + "\n"
            )
            log.flush()
            if scores["ap50"] > best:
                best = scores["ap50"]
                save_segmenter(out / "best.pt", net, config, {"step": step, "val": scores})
        if step % config.checkpoint_every == 0 or done:
            state = {
                "state_dict": net.state_dict(),
                "optimiser": optimiser.state_dict(),
                "schedule": schedule.state_dict(),
                "step": step,
                "best": best,
                "elapsed": elapsed,
            }
            torch.save(state, out / "checkpoint.tmp")
            (out / "checkpoint.tmp").replace(resume)
        if done:
            break
    progress.close()
    log.close()
    plot_curve(out / "train_log.jsonl", out / "curve.png")
    return out / "best.pt"


def plot_curve(log_path: Path, out_png: Path) -> Path:
    """Training loss and validation AP50 / mean IoU against frames seen."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [json.loads(line) for line in Path(log_path).read_text().splitlines() if line.strip()]
    train = [r for r in rows if "loss" in r]
    val = [r for r in rows if "val_ap50" in r]
    figure, (left, right) = plt.subplots(1, 2, figsize=(10, 3.6))
    left.plot([r["frames_seen"] for r in train], [r["loss"] for r in train], linewidth=0.8)
    left.set_xlabel("frames seen")
    left.set_ylabel("training loss")
    left.set_yscale("log")
    right.plot([r["frames_seen"] for r in val], [r["val_ap50"] for r in val], marker="o", label="AP50")
    right.plot(
        [r["frames_seen"] for r in val], [r["val_mean_iou"] for r in val], marker="s", label="mean IoU"
    )
    right.set_xlabel("frames seen")
    right.set_ylabel("validation (val-split bins)")
    right.set_ylim(0, 1)
    right.legend()
    figure.tight_layout()
    figure.savefig(out_png, dpi=110)
    plt.close(figure)
    return out_png
