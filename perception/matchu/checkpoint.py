"""Saving and loading MatchU weights with the configuration they were trained with."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import torch

from binpick.perception.checkpoint_file import read_checkpoint
from binpick.perception.errors import CheckpointError
from binpick.perception.matchu.inputs import InputConfig
from binpick.perception.matchu.network import MatchUNet, NetworkConfig, PPFEmbedding

# The default weights: the paper's design (Latent Fusion Transformers, a geometry-only 3D branch), the best
# validated (docs/matchu.md). `matchu.pt` beside it holds the first design's (v1), kept for comparison.
SHIPPED_CHECKPOINT = Path(__file__).with_name("checkpoints") / "matchu_lft.pt"

# What a weights file says of its point-pair features. Files without the key were trained on features
# whose two angle terms were multiplied by the PPF radius (`adopt_scaled_ppf` carries them over).
PPF_FEATURES_KEY = "ppf_features"
PPF_FEATURES = "unit-cosines"


def adopt_scaled_ppf(net: MatchUNet) -> int:
    """Make weights trained on radius-scaled PPF angle terms compute the same function on true cosines.

    Before the fix, `point_pair_features` entered cos(n1, d) and cos(n2, d) multiplied by the radius
    (0.05 or 0.15); the first linear layer of every PPF-fed MLP is linear in its input, so scaling its
    weight columns for those two terms by the same radius gives exactly the old outputs.

    Args:
        net: a network holding weights trained on the scaled features (changed in place).

    Returns:
        The number of layers rescaled.
    """
    rescaled = 0
    with torch.no_grad():
        for module in net.modules():
            if isinstance(module, PPFEmbedding):
                module[0].weight[:, 1:3] *= module.radius
                rescaled += 1
    return rescaled


def save_weights(path: Path, net: MatchUNet, inputs: InputConfig, meta: dict) -> Path:
    """Weights only (no optimiser): the file that ships."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    state = {k: v.detach().to(torch.float32).cpu() for k, v in net.state_dict().items()}
    torch.save(
        {
            "network": asdict(net.config),
            "inputs": asdict(inputs),
            "state_dict": state,
            "meta": meta,
            PPF_FEATURES_KEY: PPF_FEATURES,
        },
        tmp,
    )
    tmp.replace(path)
    return path


def load_weights(path: str | Path | None = None, device: str = "cpu") -> tuple[MatchUNet, InputConfig, dict]:
    """A saved network, its input configuration and its metadata (the shipped weights by default).

    Raises:
        CheckpointError: no file at `path`, or one that is not MatchU weights (corrupt, truncated,
            another network, or holding anything but tensors and plain containers).
    """
    path = Path(path) if path is not None else SHIPPED_CHECKPOINT
    if not path.exists():
        raise CheckpointError(
            f"no MatchU checkpoint at {path}; train one with `binpick train --config "
            "perception/matchu/configs/cpu.json --out runs/matchu` or pass checkpoint=PATH"
        )
    data = read_checkpoint(path, "MatchU weights", keys=("network", "inputs", "state_dict"), device=device)
    stored = dict(data["network"])
    if "fusion" not in stored:  # written before the paper's fusion: the first shipped design
        stored.update(fusion="v1", colors_in_3d=True)
    try:
        network_config = NetworkConfig(
            **{k: tuple(v) if isinstance(v, list) else v for k, v in stored.items()}
        )
        inputs = InputConfig(**data["inputs"])
        net = MatchUNet(network_config)
        net.load_state_dict(data["state_dict"])
    except (TypeError, ValueError, RuntimeError) as error:
        reason = " ".join(str(error).split())[:300]  # torch's message spans lines
        raise CheckpointError(f"{path} does not hold weights of a MatchU network: {reason}") from error
    if data.get(PPF_FEATURES_KEY) != PPF_FEATURES:
        adopt_scaled_ppf(net)
    net.eval()
    return net.to(device), inputs, data.get("meta", {})
