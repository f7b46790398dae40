"""The mission-file reference in docs/ is generated from the schema and up to date."""

from __future__ import annotations

from pydantic import BaseModel

from apf_mav.mission.reference import reference_markdown
from apf_mav.mission.schema import Mission
from apf_mav.planner.config import PlannerConfig
from tests.support.paths import ROOT


def test_the_reference_in_docs_is_what_the_schema_says() -> None:
    written = (ROOT / "docs" / "mission-reference.md").read_text(encoding="utf-8")
    assert written == reference_markdown(), (
        "docs/mission-reference.md is stale: python -m apf_mav.mission.reference "
        "> docs/mission-reference.md"
    )


def test_every_key_says_what_it_means() -> None:
    models: list[type[BaseModel]] = [Mission, PlannerConfig]
    seen: set[type[BaseModel]] = set()
    while models:
        model = models.pop()
        if model in seen:
            continue
        seen.add(model)
        for name, info in model.model_fields.items():
            assert info.description, f"{model.__name__}.{name} has no description"
            for arg in (info.annotation, *getattr(info.annotation, "__args__", ())):
                inner = getattr(arg, "__args__", (arg,))
                for t in (arg, *inner):
                    if isinstance(t, type) and issubclass(t, BaseModel):
                        models.append(t)
    assert len(seen) >= 7  # mission, origin, vehicle, slot, obstacle, planner, flight, fence
