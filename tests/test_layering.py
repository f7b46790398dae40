"""The house's floors, checked: what each package of apf_mav may import (docs/architecture.md),
that the pure floors stay free of the flight's dependencies, that sitl_mock stands apart, and
that the repository stands on its own (no pointers to material outside it).
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Each floor of apf_mav and the floors it may import (besides itself). Siblings on one
#: floor (sim and control) do not import each other; mavlink stands on control (an
#: autopilot states how its airframe follows a setpoint, in control's terms).
ALLOWED: dict[str, frozenset[str]] = {
    "errors": frozenset(),
    "files": frozenset({"errors"}),
    "core": frozenset({"errors"}),
    "planner": frozenset({"core", "errors"}),
    "mission": frozenset({"planner", "core", "files", "errors"}),
    "sim": frozenset({"mission", "planner", "core", "files", "errors"}),
    "control": frozenset({"mission", "planner", "core", "files", "errors"}),
    "mavlink": frozenset({"control", "mission", "planner", "core", "files", "errors"}),
    "logs": frozenset(
        {"sim", "control", "mavlink", "mission", "planner", "core", "files", "errors"}
    ),
    "flight": frozenset(
        {"logs", "control", "mavlink", "mission", "planner", "core", "files", "errors"}
    ),
    "onboard": frozenset(
        {"flight", "logs", "control", "mavlink", "mission", "planner", "core", "files",
         "errors"}
    ),
    "cli": frozenset(
        {"onboard", "flight", "logs", "sim", "control", "mavlink", "mission", "planner",
         "core", "files", "errors"}
    ),
}

#: Third-party packages only some floors may use.
RESTRICTED: dict[str, frozenset[str]] = {
    "mavsdk": frozenset({"flight"}),
    "asyncio": frozenset({"flight", "onboard", "cli"}),
    "rich": frozenset({"cli"}),
    "matplotlib": frozenset({"cli"}),
    "sitl_mock": frozenset({"cli"}),
    # the [cluster] extra: the sweep engine and its verb only, imported when a sweep runs
    "dask": frozenset({"sim", "cli"}),
    "distributed": frozenset({"sim", "cli"}),
    "pyarrow": frozenset({"sim", "cli"}),
}

#: The package's face re-exports every floor (lazily); it is no floor of its own.
FACES = {"apf_mav/__init__.py", "apf_mav/__main__.py"}


def _imports(path: Path, root: Path) -> Iterator[tuple[int, str]]:
    """(line, absolute module name) of every import in ``path``, wherever it stands
    (function bodies and ``TYPE_CHECKING`` blocks included: both are coupling)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = ".".join(path.relative_to(root).with_suffix("").parts[:-1])
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join([*base, node.module] if node.module else base)
            else:
                module = node.module or ""
            yield node.lineno, module
            for alias in node.names:  # "from apf_mav import core" imports apf_mav.core
                if module == "apf_mav":
                    yield node.lineno, f"apf_mav.{alias.name}"


def _floor(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "apf_mav" or len(parts) < 2:
        return None
    return parts[1]


def violations(root: Path = ROOT) -> list[str]:
    """Every import in apf_mav or sitl_mock that breaks the floors, as ``file:line: why``."""
    out: list[str] = []
    for path in sorted((root / "apf_mav").rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        if rel in FACES:
            continue
        own = path.relative_to(root / "apf_mav").parts[0].removesuffix(".py")
        for line, module in _imports(path, root):
            target = _floor(module)
            if target is not None and target != own and target not in ALLOWED[own]:
                out.append(f"{rel}:{line}: {own} may not import {module} ({target})")
            top = module.split(".")[0]
            if top in RESTRICTED and own not in RESTRICTED[top]:
                out.append(f"{rel}:{line}: {own} may not import {top}")
    for path in sorted((root / "sitl_mock").rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        for line, module in _imports(path, root):
            if module.split(".")[0] == "apf_mav":
                out.append(f"{rel}:{line}: sitl_mock may not import apf_mav ({module})")
    return out


def test_every_import_goes_down_a_floor() -> None:
    assert violations() == []


def test_the_check_catches_an_upward_import(tmp_path: Path) -> None:
    """The checker itself fails on an import up a floor, into a sibling, of a restricted
    package, and of apf_mav from sitl_mock."""
    for name in ("apf_mav/core", "apf_mav/sim", "apf_mav/control", "sitl_mock"):
        (tmp_path / name).mkdir(parents=True)
    for floor in ALLOWED:
        if not (tmp_path / "apf_mav" / floor).exists():
            (tmp_path / "apf_mav" / f"{floor}.py").write_text("")
    (tmp_path / "apf_mav/core/up.py").write_text("from apf_mav.flight import fly\n")
    (tmp_path / "apf_mav/sim/side.py").write_text("from apf_mav.control import SetpointLaw\n")
    (tmp_path / "apf_mav/control/ui.py").write_text("def f():\n    import rich\n")
    (tmp_path / "sitl_mock/x.py").write_text("from apf_mav import Mission\n")
    found = violations(tmp_path)
    assert any("core may not import apf_mav.flight" in v for v in found), found
    assert any("sim may not import apf_mav.control" in v for v in found), found
    assert any("control may not import rich" in v for v in found), found
    assert any("sitl_mock may not import apf_mav" in v for v in found), found


@pytest.mark.parametrize("package", ["apf_mav", "apf_mav.core", "apf_mav.planner", "apf_mav.sim"])
def test_pure_floors_load_without_the_flight(package: str) -> None:
    heavy = ["mavsdk", "rich", "asyncio", "matplotlib", "distributed", "pyarrow"]
    code = (
        f"import sys, {package}, apf_mav.sim.simulate, apf_mav.sim.sweep, apf_mav.mission\n"
        f"print(','.join(m for m in {heavy!r} if m in sys.modules))"
    )
    got = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    ).stdout.strip()
    assert got == "", f"importing {package} loaded {got}"


# --- a self-contained repository -----------------------------------------------------------
#: What no tracked file may say: the outside design file, issue numbers, the shared folder.
FORBIDDEN = {
    "DESIGN.md": re.compile(r"DESIGN\.md"),
    "an issue number": re.compile(r"\bissues?\s+#?\d+", re.IGNORECASE),
    "../shared": re.compile(r"\.\./shared"),
}
#: Where ``../shared`` may appear: the SITL launcher calls.
SHARED_ALLOWED = (".ci/run", "tests/sitl/")


def _tracked(root: Path) -> list[str]:
    try:
        out = subprocess.run(
            ["git", "ls-files"], capture_output=True, text=True, check=True, cwd=root
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the tracked files are unknown")
    return [line for line in out.splitlines() if line]


def references(root: Path, files: list[str]) -> list[str]:
    """``file:line: what`` for every forbidden reference in ``files``."""
    out: list[str] = []
    for rel in files:
        path = root / rel
        if not path.is_file() or path.suffix in (".png", ".xz", ".ulg", ".tlog"):
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        section = ""
        for n, line in enumerate(text.splitlines(), 1):
            if rel == "README.md" and line.startswith("#"):
                section = line
            for what, pattern in FORBIDDEN.items():
                if not pattern.search(line):
                    continue
                if what == "../shared" and (
                    rel.startswith(SHARED_ALLOWED)
                    or (rel == "README.md" and "test" in section.lower())
                ):
                    continue
                out.append(f"{rel}:{n}: {what}")
    return out


def test_the_repository_stands_on_its_own() -> None:
    this = Path(__file__).relative_to(ROOT).as_posix()  # it names the patterns
    files = [f for f in _tracked(ROOT) if f != this]
    assert references(ROOT, files) == []


def test_the_reference_check_can_fail(tmp_path: Path) -> None:
    (tmp_path / "a.py").write_text("# see DESIGN.md §4\n# fixed in issue 12\n")
    (tmp_path / "README.md").write_text("# Use\n../shared/x\n# Tests\n../shared/px4-sitl\n")
    (tmp_path / ".ci").mkdir()
    (tmp_path / ".ci/run").write_text("../shared/px4-sitl/px4-sitl run 3 -- x\n")
    found = references(tmp_path, ["a.py", "README.md", ".ci/run"])
    assert found == ["a.py:1: DESIGN.md", "a.py:2: an issue number", "README.md:2: ../shared"]
