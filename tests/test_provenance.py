"""Every run folder says where its figures came from, and a resume elsewhere is refused by name."""

from __future__ import annotations

import json

import pytest

from binpick.tasks.campaign import CampaignConfig, CampaignError, run_campaign
from binpick.tasks.provenance import isa_level, provenance

V3 = {"sse2", "cx16", "lahf_lm", "popcnt", "sse4_1", "sse4_2", "ssse3"} | {
    "avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave"
}  # fmt: skip


def test_the_instruction_set_level_follows_the_cpu_flags():
    assert isa_level(set()) == "unknown"
    assert isa_level({"sse2"}) == "x86-64"
    assert isa_level(V3) == "x86-64-v3"
    assert isa_level(V3 - {"avx2"}) == "x86-64-v2"
    v4 = V3 | {"avx512f", "avx512bw", "avx512cd", "avx512dq", "avx512vl"}
    assert isa_level(v4) == "x86-64-v4" and isa_level(v4 | {"amx_tile"}) == "x86-64-v4+amx"


def test_a_record_names_the_code_the_machine_and_the_packages():
    record = provenance(["binpick", "eval", "--episodes", "2"])
    assert record["command"] == "binpick eval --episodes 2"
    assert record["binpick"] and record["cpu"] and record["isa"] and record["cores"] >= 1
    assert record["packages"]["torch"].startswith("2.13") and record["packages"]["mujoco"]
    assert record["commit"] is None or len(record["commit"]) == 40


def test_a_run_folder_keeps_its_provenance_and_refuses_a_resume_elsewhere(tmp_path):
    out = tmp_path / "run"
    config = CampaignConfig.of(estimators=("oracle",), episodes=1, objects=1, overlay_episodes=0)
    run_campaign(config, out, workers=0, progress=False)
    record = json.loads((out / "provenance.json").read_text())
    assert record["first"]["isa"] == provenance()["isa"] and record["resumed"] == []
    assert "Provenance: binpick" in (out / "summary.md").read_text()
    assert "Provenance: binpick" in (out / "report.html").read_text()
    record["first"]["packages"]["torch"] = "2.0.0"  # as if the run had started on another set-up
    (out / "provenance.json").write_text(json.dumps(record))
    with pytest.raises(CampaignError, match=r"another environment \(torch: 2.0.0 -> 2.13"):
        run_campaign(config, out, workers=0, resume=True, progress=False)
    run_campaign(config, out, workers=0, resume=True, progress=False, other_environment=True)
    assert len(json.loads((out / "provenance.json").read_text())["resumed"]) == 1
