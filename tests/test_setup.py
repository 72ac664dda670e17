"""The set-up's package versions: every dependency pyproject.toml declares is pinned in
scripts/constraints.txt, inside the range pyproject.toml allows (a dependency added without
regenerating the file would install whatever version is newest that day, and the README's figures
would not come back)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]


def pinned_versions() -> dict[str, Version]:
    pins = {}
    for line in (ROOT / "scripts" / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, version = line.partition("==")
        assert sep, f"constraints.txt pins exact versions ('name==version'), not '{line}'"
        pins[canonicalize_name(name)] = Version(version)
    return pins


def declared_requirements() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = list(project["dependencies"])
    for extra in ("dev", "ray"):  # what scripts/setup.sh installs (CI: BINPICK_EXTRAS=dev,ray)
        declared += project["optional-dependencies"][extra]
    return [Requirement(text) for text in declared]


def test_every_declared_dependency_is_pinned_within_its_range():
    pins = pinned_versions()
    for requirement in declared_requirements():
        name = canonicalize_name(requirement.name)
        if name == "torch":  # pinned by scripts/setup.sh itself (the CPU build)
            assert name not in pins
            continue
        assert name in pins, f"{requirement.name} is not in scripts/constraints.txt"
        assert requirement.specifier.contains(pins[name], prereleases=True), (
            f"constraints.txt pins {requirement.name}=={pins[name]}, outside pyproject's '{requirement}'"
        )
