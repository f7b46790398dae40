"""What a plain ``pip install`` gets: every package, and the shipped missions as data."""

from __future__ import annotations

import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from tests.support.paths import ROOT


def test_every_package_is_listed_in_pyproject() -> None:
    listed = set(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    found = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for top in ("apf_mav", "sitl_mock")
        for init in (ROOT / top).rglob("__init__.py")
    }
    assert listed == found | {"apf_mav.missions"}


@pytest.mark.timeout(120)
def test_the_wheel_carries_the_shipped_missions(tmp_path: Path) -> None:
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
         "-w", str(tmp_path), str(ROOT)],
        check=True, capture_output=True, cwd=tmp_path,
    )  # fmt: skip
    (wheel,) = tmp_path.glob("apf_mav-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = {p.name for p in (ROOT / "missions").glob("*.yaml")}
    assert shipped and {f"apf_mav/missions/{n}" for n in shipped} <= names
    assert "apf_mav/mission/shipped.py" in names and "sitl_mock/px4.py" in names
