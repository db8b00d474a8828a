"""Fixtures shared by the test modules."""

from __future__ import annotations

from collections.abc import Callable

import pytest


@pytest.fixture
def short_validation(monkeypatch: pytest.MonkeyPatch) -> Callable[..., list]:
    """Training validates on its scenarios cut to their first second (100 steps instead of 2,000).

    For tests of what a validation writes and keeps (files, ``best_model.zip``, ``validation.json``), not
    of its scores: a validation of 20 s episodes costs seconds of policy calls, several per short run.
    """
    import agents.training

    full = agents.training.validation_scenarios

    def short(n: int, task: str = "wheel_speed") -> list:
        return [s.truncate(1.0) for s in full(n, task)]

    monkeypatch.setattr(agents.training, "validation_scenarios", short)
    return short
