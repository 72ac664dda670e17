"""Checkpoint files a user passes are data, never code: a pickled payload is refused unloaded, and a
corrupt, truncated or foreign file is one named error (exit 2 from the command line), not a traceback."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from binpick.objects.errors import BinpickError
from binpick.perception.checkpoint_file import read_checkpoint
from binpick.perception.errors import CheckpointError, SegmenterError

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "perception" / "matchu" / "checkpoints" / "matchu_lft.pt"
SEGMENTER = ROOT / "perception" / "segmentation" / "checkpoints" / "segmenter.pt"


class WritesAMarker:
    """Unpickling this runs os.system: what a crafted checkpoint would do."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def hostile_files(folder: Path) -> dict[str, Path]:
    """A pickled-code checkpoint, a truncated one, random bytes (seeded: the same every run), a pickle
    that underflows the unpickler's stack, a list, a dict of the wrong entries."""
    names = ("code", "truncated", "noise", "underflow", "list", "foreign")
    files = {name: folder / f"{name}.pt" for name in names}
    torch.save({"network": {}, "state_dict": WritesAMarker(folder / "MARKER")}, files["code"])
    files["truncated"].write_bytes(SHIPPED.read_bytes()[: SHIPPED.stat().st_size // 2])
    files["noise"].write_bytes(np.random.default_rng(7).bytes(4096))
    files["underflow"].write_bytes(b"\x80\x02s.")  # SETITEM on an empty stack (IndexError inside torch)
    torch.save([torch.zeros(3)], files["list"])
    torch.save({"weights": torch.zeros(3)}, files["foreign"])
    return files


EXPECTED = {
    "code": "refused to load as MatchU weights: it holds objects other than tensors",
    "truncated": "is not a readable MatchU weights file",
    "noise": "is not a readable MatchU weights file",
    "underflow": "is not a readable MatchU weights file",
    "list": "holds a list, not a dictionary",
    "foreign": "has no 'network', 'inputs', 'state_dict' entry",
}


@pytest.mark.parametrize("kind", sorted(EXPECTED))
def test_matchu_weights_refuse_hostile_files_without_running_them(tmp_path, kind):
    from binpick.perception.matchu.checkpoint import load_weights

    path = hostile_files(tmp_path)[kind]
    with pytest.raises(CheckpointError, match=EXPECTED[kind]) as refused:
        load_weights(path)
    assert str(path) in str(refused.value)
    assert not (tmp_path / "MARKER").exists()


@pytest.mark.parametrize("kind", ["code", "truncated", "underflow", "list"])
def test_the_segmenter_refuses_hostile_checkpoints(tmp_path, kind):
    from binpick.perception.segmentation.learned import load_network

    with pytest.raises(SegmenterError, match=str(tmp_path)):
        load_network(hostile_files(tmp_path)[kind])
    assert not (tmp_path / "MARKER").exists()


def test_the_shipped_checkpoints_are_plain_data():
    for path in (*SHIPPED.parent.glob("*.pt"), SEGMENTER):
        assert isinstance(read_checkpoint(path, "checkpoint", ("state_dict",)), dict)


def test_a_training_run_refuses_a_hostile_resume_or_initial_checkpoint(tmp_path):
    from binpick.perception.matchu.train import TrainConfig, load_state

    files = hostile_files(tmp_path)
    with pytest.raises(CheckpointError, match="refused to load"):
        load_state(TrainConfig(), tmp_path / "run", files["code"], torch.device("cpu"))
    (tmp_path / "run").mkdir()
    shutil.copy(files["code"], tmp_path / "run" / "checkpoint.pt")
    with pytest.raises(CheckpointError, match="refused to load as MatchU training checkpoint"):
        load_state(TrainConfig(), tmp_path / "run", None, torch.device("cpu"))
    assert not (tmp_path / "MARKER").exists()


def test_the_command_line_names_a_bad_checkpoint_and_exits_2(tmp_path):
    path = hostile_files(tmp_path)["code"]
    (tmp_path / "dataset").mkdir()
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "binpick.tasks.cli",
            "estimate",
            "--estimator",
            "matchu",
            "--option",
            f"checkpoint={path}",
            "--dataset",
            str(tmp_path / "dataset"),
            "--out",
            str(tmp_path / "out.csv"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr and "refused to load as MatchU weights" in result.stderr
    assert not (tmp_path / "MARKER").exists()


def test_checkpoint_errors_are_binpick_errors():
    assert issubclass(CheckpointError, BinpickError) and issubclass(SegmenterError, BinpickError)


FAST_SUBSET = (
    "symlink out",
    "mass nan",
    "symmetry axis",
    "10 M faces declared",
    "pickled code",
    "log without config",
)


def test_the_hostile_input_benchmark_passes_on_a_fast_subset(tmp_path):
    """scripts/bench_hostile.py (every case there: docs/benchmarks.md), one or two cases of each kind."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_hostile", ROOT / "scripts" / "bench_hostile.py")
    bench = importlib.util.module_from_spec(spec)
    sys.modules["bench_hostile"] = bench  # its dataclasses look their module up
    spec.loader.exec_module(bench)
    cases = {case.name: case for case in bench.cases()}
    assert len(cases) >= 40
    for name in FAST_SUBSET:
        result = bench.run_case(cases[name], tmp_path / "cases")
        assert all(result["checks"].values()), result


def test_run_folder_files_are_replaced_whole_or_not_at_all(tmp_path):
    """A writer that fails half way leaves the old file as it was and no temporary file behind; the
    temporary file keeps the suffix, so that matplotlib writes the format the name asks for."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from binpick.tasks.campaign.atomic import write_atomically

    target = tmp_path / "summary.md"
    target.write_text("the old summary\n")

    def half_then_fail(path: Path) -> None:
        path.write_text("half of a new")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_atomically(target, half_then_fail)
    assert target.read_text() == "the old summary\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.md"]
    figure = plt.figure()
    write_atomically(tmp_path / "plot.png", lambda path: figure.savefig(path))
    plt.close(figure)
    assert (tmp_path / "plot.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plot.png", "summary.md"]
