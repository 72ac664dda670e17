"""A seeded campaign's rows do not depend on the CPU's instruction set: binpick pins every numerical
library's kernels to one x86-64 level before they load (`binpick.tasks.numerics`). The end-to-end check
imitates an older CPU on this one with each library's own switches (this file's table, not binpick's)
and compares the rows with those of binpick's pins at that level."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from binpick.tasks import numerics
from binpick.tasks.campaign.episode import seeded_fields

# An x86-64-v2 (SSE4.2) CPU as each library can be told to see this one (scripts/bench_isa.py measures
# which stage each moves when binpick's pins are off).
IMITATED_OLDER_CPU = {
    "ATEN_CPU_CAPABILITY": "default",  # torch's ATen kernels
    "MKL_ENABLE_INSTRUCTIONS": "SSE4_2",
    "MKL_CBWR": "SSE4_2",
    "ONEDNN_MAX_CPU_ISA": "SSE41",
    "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",  # NumPy's SIMD loops
    "OPENBLAS_CORETYPE": "Nehalem",
    "GALLIUM_OVERRIDE_CPU_CAPS": "sse4.1",  # Mesa's llvmpipe, the renderer
    "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX",  # libm's exp, sin, ... variants
}


def _environment(**extra: str) -> dict[str, str]:
    variables = {k for level in numerics.LEVELS.values() for k in level} | {numerics.VARIABLE, "PYTHONPATH"}
    return {k: v for k, v in os.environ.items() if k not in variables} | extra


def _python(code: str, **extra: str) -> dict:
    result = subprocess.run(
        [sys.executable, "-c", code], env=_environment(**extra), capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


STATE = "import json, binpick.tasks.numerics as n; print(json.dumps(n.state()))"


def test_the_level_never_asks_for_more_than_the_cpu_has(monkeypatch):
    monkeypatch.setattr(numerics, "machine_level", lambda: "x86-64-v2")
    assert numerics.chosen_level("auto") == "x86-64-v2"
    assert numerics.chosen_level("x86-64-v3") == "x86-64-v2"  # v3 kernels would crash a v2 CPU
    assert numerics.chosen_level("native") == "native"
    monkeypatch.setattr(numerics, "machine_level", lambda: "unknown")  # e.g. not x86
    assert numerics.chosen_level("auto") == "native"
    with pytest.raises(
        ValueError, match="BINPICK_NUMERICS='avx9': choose one of x86-64-v3, x86-64-v2, native"
    ):
        numerics.chosen_level("avx9")


def test_the_pins_keep_what_the_user_set_and_say_whether_they_hold():
    state = _python(STATE, BINPICK_NUMERICS="x86-64-v2", OPENBLAS_CORETYPE="Prescott")
    assert state["level"] == "x86-64-v2" and state["holds_in_this_process"] is False  # glibc's: at start
    assert state["already_set"] == {"OPENBLAS_CORETYPE": "Prescott"}
    assert state["set_by_binpick"]["ATEN_CPU_CAPABILITY"] == "default"
    loaded_first = _python("import numpy\n" + STATE, BINPICK_NUMERICS="x86-64-v3")
    assert loaded_first["loaded_before"] == ["numpy"] and loaded_first["holds_in_this_process"] is False
    assert _python(STATE, BINPICK_NUMERICS="native")["set_by_binpick"] == {}


def _campaign(out: Path, **extra: str) -> tuple[list[dict], dict]:
    command = [
        sys.executable, "-m", "binpick.tasks.cli", "eval", "--estimators", "oracle,ppf", "--episodes", "2",
        "--objects", "3", "--max-attempts", "4", "--workers", "1", "--overlay-episodes", "0",
        "--no-progress", "--out", str(out),
    ]  # fmt: skip
    result = subprocess.run(command, env=_environment(**extra), capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-2000:]
    rows = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    rows = [seeded_fields(r) for r in rows]
    return sorted(rows, key=lambda r: (r["estimator"], r["episode"], r["attempt"])), json.loads(
        (out / "provenance.json").read_text()
    )


@pytest.mark.e2e
@pytest.mark.skipif(numerics.machine_level() == "unknown", reason="the pins are for x86-64 CPUs")
def test_a_seeded_campaign_on_an_imitated_older_cpu_gives_the_rows_of_binpicks_pins(tmp_path):
    pinned, pinned_provenance = _campaign(tmp_path / "pinned", BINPICK_NUMERICS="x86-64-v2")
    imitated, imitated_provenance = _campaign(
        tmp_path / "imitated", BINPICK_NUMERICS="native", **IMITATED_OLDER_CPU
    )
    assert pinned_provenance["first"]["numerics"] == "x86-64-v2"
    assert imitated_provenance["first"]["numerics"] == "native"
    assert len(pinned) >= 6 and any(r["estimator"] == "ppf" and r.get("pose_errors") for r in pinned)
    assert pinned == imitated  # every field: outcomes, poses, grasps, lift heights to the last digit
