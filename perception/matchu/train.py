"""`binpick train`: render training data from the simulator (training split only), train MatchU, validate
on the validation split (objects neither trained on nor tested on), checkpoint, resume. Everything is
seeded; the log records samples seen and wall time; the weights that validate best are kept apart."""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from binpick.perception.checkpoint_file import read_checkpoint
from binpick.perception.matchu.batch import collate
from binpick.perception.matchu.checkpoint import (
    PPF_FEATURES,
    PPF_FEATURES_KEY,
    adopt_scaled_ppf,
    save_weights,
)
from binpick.perception.matchu.data import DataConfig, Sample, load_shards, render_shards
from binpick.perception.matchu.inputs import InputConfig
from binpick.perception.matchu.losses import LossConfig, matchu_loss
from binpick.perception.matchu.network import MatchUNet, NetworkConfig

VALIDATION_SEED_BASE = 900_000  # validation scenes: validation-split objects, seeds never used for training
PRECISIONS = ("auto", "fp32", "bf16")


@dataclass
class TrainConfig:
    seed: int = 0
    train_scenes: int = 3000
    val_scenes: int = 40
    batch_size: int = 4
    learning_rate: float = 3e-4
    weight_decay: float = 1e-4
    steps: int = 20000
    max_hours: float | None = None  # stop (after a checkpoint) when this much wall time has passed
    precision: str = (
        "auto"  # bf16 autocast of the forward pass, "fp32", or "auto": bf16 on CUDA or an AMX CPU
    )
    val_split: str = "val"  # objects used for validation and model selection (never "test")
    log_every: int = 25
    validate_every: int = 500
    checkpoint_every: int = 250
    val_pose_targets: int = 40
    val_bop_scenes: int = 5  # held-out training-split scenes exported in BOP format for a full AR
    start_after_scenes: int | None = None  # start training once this many scenes are rendered (None: all)
    reload_every: int = 250  # steps between looking for shards added by a parallel `--render-only` run
    threads: int | None = None
    network: NetworkConfig = field(default_factory=NetworkConfig)
    inputs: InputConfig = field(default_factory=InputConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    data: DataConfig = field(default_factory=DataConfig)

    @classmethod
    def from_json(cls, path: Path) -> TrainConfig:
        from binpick.perception.config_json import config_from_json

        return config_from_json(
            cls,
            path,
            {"network": NetworkConfig, "inputs": InputConfig, "loss": LossConfig, "data": DataConfig},
        )

    def as_dict(self) -> dict:
        return asdict(self)


def validation_export(out: Path, config: TrainConfig) -> Path | None:
    """A small BOP export of validation-split scenes, for the full AR during validation."""
    if config.val_bop_scenes <= 0:
        return None
    from binpick.sim import SceneConfig
    from binpick.sim.bop import export_dataset

    root = out / "cache" / f"val_bop_{config.val_split}"
    if not (root / "models" / "models_info.json").exists():
        scene = SceneConfig(num_objects=5, split=config.val_split, n_procedural=config.data.n_procedural)
        export_dataset(
            root,
            split=config.val_split,
            n_scenes=config.val_bop_scenes,
            seed=VALIDATION_SEED_BASE + 50_000,
            config=scene,
            progress=False,
        )
    return root


VALIDATION_PRESETS = {"matchu-fast": "val_ar", "matchu": "val_ar_matchu"}  # preset -> log key


def validation_ar(net: MatchUNet, config: TrainConfig, root: Path) -> dict[str, float]:
    """BOP AR and ADD(-S)-0.1d of `matchu-fast` and `matchu` with the network being trained."""
    from binpick.perception.matchu.estimator import MatchUEstimator
    from binpick.perception.runner import run_on_dataset
    from binpick.perception.scoring import score_results
    from binpick.sim.bop import BopDataset

    dataset = BopDataset(root)
    result = {}
    for preset, key in VALIDATION_PRESETS.items():
        estimator = MatchUEstimator.from_network(net, config.inputs, preset=preset)
        rows = [r.as_row() for r in run_on_dataset(estimator, dataset, progress=False) if r.estimated]
        overall = score_results(dataset, rows, progress=False).overall
        result[key] = overall.ar
        result[key.replace("_ar", "_add_01d")] = overall.add_01d
    return result


def validate(
    net: MatchUNet, samples: list[Sample], config: TrainConfig, bop_root: Path | None = None
) -> dict[str, float]:
    """Mean losses and fine-match inlier ratio on validation-split scenes, AR_MSSD of one-hypothesis poses
    on their samples, and the full BOP AR of `matchu-fast` and `matchu` on a validation BOP export."""
    from binpick.perception.matchu.pose import PoseConfig, correspondences, hypotheses
    from binpick.perception.metrics import MSSD_THRESHOLDS

    net.eval()
    totals: dict[str, float] = {}
    batches = 0
    mssd_recall = []
    with torch.no_grad():
        for start in range(0, len(samples), config.batch_size):
            chunk = samples[start : start + config.batch_size]
            batch = collate([s.inputs for s in chunk], [s.T_cam_obj for s in chunk])
            losses = matchu_loss(net(batch), batch, config.loss, config.inputs.k_fine, net.dustbin)
            for key, value in losses.items():
                totals[key] = totals.get(key, 0.0) + float(value)
            batches += 1
        pose_config = PoseConfig(hypotheses=1, icp=False)
        rng = np.random.default_rng(0)
        for sample in samples[: config.val_pose_targets]:
            batch = collate([sample.inputs])
            out = net(batch)
            m_idx, s_idx, w = correspondences(
                out, batch, net.dustbin, pose_config.kappa, config.inputs.k_fine, pose_config.min_confidence
            )
            if len(m_idx) < 3:
                mssd_recall.append(0.0)
                continue
            pose = hypotheses(
                sample.inputs.model.points[m_idx],
                sample.inputs.scene.points[s_idx],
                w,
                sample.inputs.diameter,
                pose_config,
                rng,
            )[0]
            points = sample.inputs.model.points
            error = np.linalg.norm(
                (points @ pose[:3, :3].T + pose[:3, 3])
                - (points @ sample.T_cam_obj[:3, :3].T + sample.T_cam_obj[:3, 3]),
                axis=1,
            ).max()
            mssd_recall.append(float(np.mean(error < MSSD_THRESHOLDS * sample.inputs.diameter)))
        result = {f"val_{k}": v / max(batches, 1) for k, v in totals.items()}
        result["val_ar_mssd_fast"] = float(np.mean(mssd_recall)) if mssd_recall else 0.0
        if bop_root is not None:
            result.update(validation_ar(net, config, bop_root))
    net.train()
    return result


def plot_log(log_path: Path, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [json.loads(line) for line in log_path.read_text().splitlines() if line.strip()]
    train = [r for r in rows if r.get("kind") == "train"]
    val = [r for r in rows if r.get("kind") == "val"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for key in ("loss", "coarse", "bridge", "fine"):
        axes[0].plot([r["samples"] for r in train], [r[key] for r in train], label=key)
    for key in ("val_loss",):
        axes[0].plot([r["samples"] for r in val], [r[key] for r in val], "o-", label=key)
    axes[0].set_xlabel("training samples seen")
    axes[0].set_ylabel("loss")
    axes[0].legend()
    axes[1].plot(
        [r["samples"] for r in val], [r["val_inlier_ratio"] for r in val], "o-", label="fine inlier ratio"
    )
    axes[1].plot(
        [r["samples"] for r in val],
        [r["val_ar_mssd_fast"] for r in val],
        "s-",
        label="AR_MSSD (1 hyp, no ICP)",
    )
    for key, label in (("val_ar", "BOP AR matchu-fast"), ("val_ar_matchu", "BOP AR matchu")):
        points = [(r["samples"], r[key]) for r in val if key in r]
        if points:
            axes[1].plot(*zip(*points, strict=True), "^-", label=label)
    axes[1].set_xlabel("training samples seen")
    axes[1].set_ylim(0, 1)
    axes[1].legend()
    axes[1].set_title("validation split (unseen objects)")
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)


def training_seeds(config: TrainConfig) -> range:
    return range(config.seed * 1_000_000, config.seed * 1_000_000 + config.train_scenes)


def shard_paths(out: Path, seeds: range) -> list[Path]:
    return [out / "cache" / "train" / f"scene_{seed:07d}.npz" for seed in seeds]


def check_no_test_objects(samples: list[Sample]) -> None:
    from binpick.objects import split_names

    held_out = set(split_names("test")) | set(split_names("val"))
    leaked = {s.name for s in samples} & held_out
    if leaked:
        raise RuntimeError(f"test or validation objects found in the training data: {sorted(leaked)}")


def validation_shards(config: TrainConfig, out: Path) -> list[Path]:
    """Rendered validation-split scenes (their losses and one-hypothesis poses)."""
    from dataclasses import replace

    return render_shards(
        out / "cache" / f"val_{config.val_split}",
        range(VALIDATION_SEED_BASE, VALIDATION_SEED_BASE + config.val_scenes),
        replace(config.data, split=config.val_split),
        config.inputs,
        desc="validation scenes",
    )


def render_only(config: TrainConfig, out: Path) -> None:
    """Render the configured training and validation scenes (for a parallel renderer or a cache)."""
    check_config(config)
    validation_shards(config, out)
    # Last seed first: a training run started beside this renders the first seeds itself, and the two
    # meet in the middle instead of rendering the same scenes twice.
    seeds = training_seeds(config)
    render_shards(out / "cache" / "train", seeds[::-1], config.data, config.inputs, desc="training scenes")


def pick_device(name: str | None = None) -> torch.device:
    """The requested torch device, else CUDA when present, else the CPU."""
    if name:
        return torch.device(name)
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def cpu_has_amx() -> bool:
    """Whether this CPU has AMX-BF16 tiles (where bf16 autocast pays; without them it is slower)."""
    try:
        return "amx_bf16" in Path("/proc/cpuinfo").read_text()
    except OSError:
        return False


def resolve_precision(precision: str, device: torch.device) -> str:
    """`auto` -> bf16 on CUDA or an AMX CPU, else fp32 (bf16 measured 0.56x the speed of fp32 on an
    AVX-512 CPU without AMX: scripts/bench_matchu_precision.py)."""
    if precision != "auto":
        return precision
    return "bf16" if device.type == "cuda" or cpu_has_amx() else "fp32"


def check_config(config: TrainConfig) -> None:
    """Refuse settings that would train on test objects or cannot run."""
    if config.data.split != "train":
        raise ValueError(f"MatchU trains on the train split only, not '{config.data.split}'")
    if config.val_split not in ("val", "train"):
        raise ValueError(f"validation uses the 'val' split (or 'train'), not '{config.val_split}'")
    if config.precision not in PRECISIONS:
        raise ValueError(f"unknown precision '{config.precision}'; expected one of {PRECISIONS}")
    from binpick.sim.config import BinConfig

    BinConfig.preset(config.data.bin)  # a ValueError names the presets
    if config.data.catalogue is not None:
        from binpick.objects.catalogue import refuse_held_out_parts

        refuse_held_out_parts(config.data.catalogue, "MatchU training")


@dataclass
class TrainState:
    """What a checkpoint resumes: the network, the optimiser and the counters."""

    net: MatchUNet
    optimiser: torch.optim.Optimizer
    step: int = 0
    seen: int = 0
    wall: float = 0.0
    best: float = -1.0  # best validation AR of `matchu` so far (model selection)
    initialised_from: str = ""  # e.g. "matchu.pt: 115 of 608 tensors" (warm start); "" from scratch


def load_state(config: TrainConfig, out: Path, init_weights: Path | None, device: torch.device) -> TrainState:
    """Resume from out/checkpoint.pt, else start from `init_weights` (when given), else from scratch."""
    net = MatchUNet(config.network).to(device)
    optimiser = torch.optim.AdamW(net.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    state = TrainState(net, optimiser)
    checkpoint_path = out / "checkpoint.pt"
    if checkpoint_path.exists():
        saved = read_checkpoint(
            checkpoint_path, "MatchU training checkpoint", ("network", "optimiser"), device=device
        )
        net.load_state_dict(saved["network"])
        if saved.get(PPF_FEATURES_KEY) != PPF_FEATURES:
            adopt_scaled_ppf(net)  # the optimiser's moments for those columns are kept as they were
        optimiser.load_state_dict(saved["optimiser"])
        state.step, state.seen, state.wall = saved["step"], saved["samples"], saved["wall"]
        state.best = saved.get("best", -1.0)
        state.initialised_from = saved.get("initialised_from", "")
    elif init_weights is not None:
        initial = read_checkpoint(init_weights, "MatchU weights", ("state_dict",), device=device)
        copied, total = warm_start(net, initial["state_dict"], init_weights)
        if initial.get(PPF_FEATURES_KEY) != PPF_FEATURES:
            adopt_scaled_ppf(net)
        state.initialised_from = (
            f"{init_weights}: {copied} of {total} tensors; optimiser and learning-rate schedule started "
            f"afresh (step 0 of {config.steps})"
        )
        print(
            f"warm start: the weights of {init_weights}; the optimiser (AdamW moments) and the cosine "
            f"schedule start afresh: {config.learning_rate:g} at step 0, down to 0 at step {config.steps} "
            "(a resume of this run's checkpoint.pt keeps both)"
        )
        if copied == total:  # the same network: training goes on, and so do its counters
            state.seen = int(initial.get("meta", {}).get("samples_seen", 0))
            state.wall = float(initial.get("meta", {}).get("train_wall_s", 0.0))
    return state


def warm_start(net: MatchUNet, weights: dict[str, torch.Tensor], source: Path) -> tuple[int, int]:
    """Copy every tensor of `weights` whose name and shape match one of `net`'s (all of them when the
    architecture is the same; e.g. only the image and point encoders of an older network); returns
    (tensors copied, tensors in net). The rest keep their fresh initialisation."""
    own = net.state_dict()
    matching = {k: v for k, v in weights.items() if k in own and own[k].shape == v.shape}
    if not matching:
        raise ValueError(
            f"{source}: none of its {len(weights)} tensors matches this network's names and shapes "
            f"(expected a MatchU checkpoint, e.g. perception/matchu/checkpoints/matchu.pt)"
        )
    net.load_state_dict(matching, strict=False)
    params = sum(v.numel() for v in matching.values())
    print(
        f"initial weights from {source}: {len(matching)} of {len(own)} tensors "
        f"({params / 1e6:.2f} M of {sum(v.numel() for v in own.values()) / 1e6:.2f} M values); "
        "the rest start fresh"
    )
    return len(matching), len(own)


def save_state(
    state: TrainState, config: TrainConfig, out: Path, export: Path, loaded: int, samples: int
) -> None:
    checkpoint_path = out / "checkpoint.pt"
    torch.save(
        {
            "network": state.net.state_dict(),
            "optimiser": state.optimiser.state_dict(),
            "step": int(state.step),
            "samples": int(state.seen),
            "wall": float(state.wall),
            "best": float(state.best),  # plain numbers: the file loads with weights_only
            "initialised_from": state.initialised_from,
            PPF_FEATURES_KEY: PPF_FEATURES,
        },
        checkpoint_path.with_suffix(".tmp"),
    )
    checkpoint_path.with_suffix(".tmp").replace(checkpoint_path)
    save_weights(export, state.net, config.inputs, weights_meta(state, config, loaded, samples))


def weights_meta(state: TrainState, config: TrainConfig, loaded: int, samples: int) -> dict:
    return {
        "step": state.step,
        "samples_seen": state.seen,
        "train_wall_s": round(state.wall, 1),
        "seed": config.seed,
        "initialised_from": state.initialised_from,
        "precision": config.precision,
        "train_scenes_loaded": loaded,
        "train_samples": samples,
        "objects": "train split only (shipped non-HOPE, non-validation scans + procedural)",
    }


def train_step(state: TrainState, config: TrainConfig, batch: dict) -> dict[str, torch.Tensor]:
    """One optimiser step; the forward pass under bf16 autocast when configured, the loss in fp32."""
    lr = config.learning_rate * 0.5 * (1 + np.cos(np.pi * min(state.step / config.steps, 1.0)))
    for group in state.optimiser.param_groups:
        group["lr"] = lr
    device_type = batch["crop"].device.type
    with torch.autocast(device_type, dtype=torch.bfloat16, enabled=config.precision == "bf16"):
        outputs = state.net(batch)
    outputs = {k: v.float() for k, v in outputs.items()}
    losses = matchu_loss(outputs, batch, config.loss, config.inputs.k_fine, state.net.dustbin)
    state.optimiser.zero_grad()
    losses["loss"].backward()
    torch.nn.utils.clip_grad_norm_(state.net.parameters(), 1.0)
    state.optimiser.step()
    state.step += 1
    state.seen += config.batch_size
    return {**losses, "lr": torch.tensor(lr)}


def train(
    config: TrainConfig,
    out: Path,
    export: Path | None = None,
    init_weights: Path | None = None,
    device: str | None = None,
) -> Path:
    """Train (resuming from `out/checkpoint.pt` if present, else starting from `init_weights` if given,
    e.g. the shipped checkpoint on a fresh machine); returns the exported weights path. The weights with
    the best validation AR of `matchu` so far are kept in `best.pt` beside the export."""
    check_config(config)
    config.precision = resolve_precision(config.precision, pick_device(device))
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(config.as_dict(), indent=1))
    if config.threads:
        torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    # setup: validation data, the first training shards, the network
    val_samples = load_shards(validation_shards(config, out))
    val_bop = validation_export(out, config)
    train_seeds = training_seeds(config)
    first = train_seeds[: config.start_after_scenes] if config.start_after_scenes else train_seeds
    render_shards(out / "cache" / "train", first, config.data, config.inputs, desc="training scenes")
    loaded: set[Path] = set()
    samples: list[Sample] = []

    def refresh() -> None:
        fresh = [p for p in shard_paths(out, train_seeds) if p.exists() and p not in loaded]
        new = load_shards(fresh)
        check_no_test_objects(new)
        samples.extend(new)
        loaded.update(fresh)

    refresh()
    target_device = pick_device(device)
    state = load_state(config, out, init_weights, target_device)
    rng = np.random.default_rng([config.seed, state.step])
    if state.step:
        torch.manual_seed(config.seed + state.step)
    export = export or out / "matchu.pt"
    best_path = export.with_name("best.pt")
    log_path = out / "train_log.jsonl"
    state.net.train()
    session_start = time.perf_counter()
    progress = tqdm(total=config.steps, initial=state.step, desc="training", unit="step")
    running: dict[str, float] = {}
    # loop: step, log, validate, checkpoint, look for new shards
    with open(log_path, "a") as log:
        while state.step < config.steps:
            tick = time.perf_counter()
            chosen = rng.choice(len(samples), size=config.batch_size, replace=False)
            batch = collate(
                [samples[i].inputs for i in chosen],
                [samples[i].T_cam_obj for i in chosen],
                device=target_device,
            )
            losses = train_step(state, config, batch)
            state.wall += time.perf_counter() - tick
            for key, value in losses.items():
                running[key] = running.get(key, 0.0) + float(value.detach())
            progress.update(1)
            step = state.step
            if step % config.log_every == 0:
                row = {
                    "kind": "train",
                    "step": step,
                    "samples": state.seen,
                    "wall_s": round(state.wall, 1),
                    **{k: v / config.log_every for k, v in running.items()},
                }
                log.write(json.dumps(row) + "\n")
                log.flush()
                progress.set_postfix(loss=f"{row['loss']:.3f}", fine=f"{row['fine']:.3f}")
                running = {}
            if step % config.validate_every == 0 or step == config.steps:
                row = {
                    "kind": "val",
                    "step": step,
                    "samples": state.seen,
                    "wall_s": round(state.wall, 1),
                    **validate(state.net.cpu(), val_samples, config, val_bop),
                }
                state.net.to(target_device)  # validation runs on the CPU (the pose solver is numpy)
                selected = row.get("val_ar_matchu", row.get("val_ar", -row["val_loss"]))
                if selected > state.best:
                    state.best = selected
                    row["best"] = True
                    save_weights(
                        best_path,
                        state.net,
                        config.inputs,
                        weights_meta(state, config, len(loaded), len(samples)),
                    )
                log.write(json.dumps(row) + "\n")
                log.flush()
                plot_log(log_path, out / "loss_curve.png")
            out_of_time = (
                config.max_hours is not None and time.perf_counter() - session_start > config.max_hours * 3600
            )
            if step % config.checkpoint_every == 0 or step == config.steps or out_of_time:
                save_state(state, config, out, export, len(loaded), len(samples))
            if out_of_time:
                break
            if step % config.reload_every == 0 and len(loaded) < len(train_seeds):
                refresh()
    progress.close()
    plot_log(log_path, out / "loss_curve.png")
    return export
