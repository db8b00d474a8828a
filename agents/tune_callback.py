"""The Tune callback that records a sweep's Tune state as Tune writes it ([`agents.tune_state`][]; imports Ray)."""

from __future__ import annotations

from typing import Any

from ray.tune import Callback

from agents.tune_state import record_active


class HashTuneState(Callback):  # type: ignore[misc]
    """Hashes the tracked files of the active sweep folder after every step of Tune's loop, checkpoint and end.

    Tune saves its experiment state inside a step, before the step's callbacks run, so the hash follows
    each save; a file whose size and modification time are unchanged is not hashed again.
    """

    def __init__(self) -> None:
        self._seen: dict[str, tuple[int, int]] = {}

    def __getstate__(self) -> dict[str, Any]:
        return {}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._seen = {}

    def on_step_end(self, iteration: int, trials: list[Any], **info: Any) -> None:
        """After Tune's step (and its experiment-state save)."""
        record_active(self._seen)

    def on_checkpoint(self, iteration: int, trials: list[Any], trial: Any, checkpoint: Any, **info: Any) -> None:
        """After a trial's checkpoint reached the experiment folder."""
        record_active(self._seen)

    def on_experiment_end(self, trials: list[Any], **info: Any) -> None:
        """At the end of the experiment."""
        record_active(self._seen)
