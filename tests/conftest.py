"""Shared fixtures: the test data folder and hypothesis profiles."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest
from hypothesis import settings

DATA = Path(__file__).parent / "data"

settings.register_profile("fast", max_examples=50, deadline=None)
settings.register_profile("slow", max_examples=1000, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "fast"))


def reference_files(*algorithms: str) -> list[Path]:
    """The reference results of the given algorithms, sorted."""
    return sorted(p for p in (DATA / "reference").glob("*.json")
                  if p.name.split(".")[-2] in algorithms)


def read_json(p: Path) -> Any:
    return json.loads(p.read_text())


@pytest.fixture
def data() -> Path:
    return DATA
