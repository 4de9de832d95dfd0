"""Packaging metadata (issue #14): an SPDX license expression, not the deprecated table."""

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_license_is_an_spdx_expression_with_its_file():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert project["project"]["license"] == "MIT"
    assert project["project"]["license-files"] == ["LICENSE"] and (ROOT / "LICENSE").read_text().startswith(
        "MIT License"
    )
    setuptools_req = [r for r in project["build-system"]["requires"] if r.startswith("setuptools")]
    assert setuptools_req == ["setuptools>=77"]  # the first to read SPDX expressions (PEP 639)
