"""The missions shipped with apf_mav, by name: ``apf-mav fly demo`` works after a plain
``pip install``, wherever the files were installed.

The repository's top-level ``missions/`` is installed as the package data
``apf_mav.missions`` (pyproject's package-dir mapping); in a source checkout it is the
same folder.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from apf_mav.errors import MissionError

__all__ = ["ALIASES", "describe", "resolve", "shipped"]

#: Short names for shipped missions.
ALIASES = {"demo": "formation"}


def shipped() -> dict[str, Path]:
    """Every shipped mission: name (the file's stem) → its file, by name."""
    folder = resources.files("apf_mav.missions")
    found = {
        Path(str(entry)).stem: Path(str(entry))
        for entry in folder.iterdir()
        if entry.name.endswith(".yaml")
    }
    return dict(sorted(found.items()))


def describe(path: Path) -> str:
    """A mission file's first comment line, its one-line description."""
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            return line.lstrip("#").strip()
        if line.strip():
            break
    return ""


def resolve(name_or_path: str) -> Path:
    """A mission file: ``name_or_path`` itself if it exists or looks like a path, else the
    shipped mission of that name (or alias); an unknown name is a one-line error."""
    path = Path(name_or_path)
    if path.exists() or path.suffix or len(path.parts) > 1:
        return path
    missions = shipped()
    name = ALIASES.get(name_or_path, name_or_path)
    if name in missions:
        return missions[name]
    import difflib

    names = sorted([*missions, *ALIASES])
    close = difflib.get_close_matches(name_or_path, names, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise MissionError(
        f"no such file, nor a shipped mission{hint}; shipped: {', '.join(names)}",
        file=name_or_path,
    )
