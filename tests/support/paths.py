"""Where things are in the repository, for the tests."""

from __future__ import annotations

from pathlib import Path

#: The repository's root.
ROOT = Path(__file__).resolve().parents[2]
#: The shipped missions.
MISSIONS = ROOT / "missions"
