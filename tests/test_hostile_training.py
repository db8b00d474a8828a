"""Issue 18, the training / model-file / sweep / Ray side: hostile inputs give one line, never a traceback."""

from __future__ import annotations

import pytest

from evaluation.io import PATH_COMPONENT_MAX, path_component


@pytest.mark.parametrize("bad", ["", ".", "..", "a/b", "../../escaped", "a\\b", "a\x00b",
                                 "x" * (PATH_COMPONENT_MAX + 1)])
def test_path_component_refuses(bad: str) -> None:
    with pytest.raises(ValueError, match="sweep name"):
        path_component(bad, "sweep name")


@pytest.mark.parametrize("good", ["ppo", "pid+ppo", "my sweep.v2", "x" * PATH_COMPONENT_MAX])
def test_path_component_accepts(good: str) -> None:
    assert path_component(good, "study") == good
