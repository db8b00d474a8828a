"""Training callbacks that keep a run folder's meta.json true while training runs.

* [`WallClock`][]: the wall time of every segment of a run (killed ones included, up to
  their last heartbeat);
* [`Heartbeat`][]: rewrites ``wall_time_s`` and ``steps_done`` every
  [`HEARTBEAT_S`][] seconds;
* [`HashedCheckpoints`][]: SB3's ``CheckpointCallback`` that records the sha256 of every
  file of a checkpoint as soon as it is written (resume loads only verified checkpoints); the
  normalization is saved as JSON ([`agents.normalization`][]), never as SB3's pickle.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

from agents import normalization
from agents.runs import CHECKPOINTS, checkpoint_files, record_hashes, write_meta

#: Seconds between the updates of a running run's wall time and step count in meta.json.
HEARTBEAT_S = 10.0


class WallClock:
    """Seconds spent on a run: ``before`` (earlier segments) plus this segment so far."""

    def __init__(self, before: float = 0.0) -> None:
        self.before = before
        self.start = time.monotonic()

    def total(self) -> float:
        """Wall time of the run so far [s]."""
        return self.before + time.monotonic() - self.start


class LogStdSchedule(BaseCallback):
    """The exploration noise on a schedule: log σ from its value at the start to ``final`` linearly in timesteps.

    For Gaussian policies with a state-independent log σ (PPO, A2C, RecurrentPPO without gSDE): the parameter
    is taken from the optimizer's hands (``requires_grad`` off) and set before every rollout to
    ``start + (final − start) · t / total``, t the model's timesteps (so a resumed run continues the same line).
    ``start`` is the log σ the model starts with (``init_log_std`` where it is set).  Why: PPO's learned σ ends
    near 0.1 of the action range, several times the precision a tracking controller needs (docs/results).
    """

    def __init__(self, start: float, final: float, total_timesteps: int) -> None:
        super().__init__()
        self.start, self.final, self.total = float(start), float(final), int(total_timesteps)

    def _on_training_start(self) -> None:
        log_std: Any = getattr(self.model.policy, "log_std", None)
        if log_std is None or getattr(self.model.policy, "use_sde", False):
            raise ValueError("final_log_std needs a Gaussian policy with a state-independent log σ (PPO, A2C or "
                             "RecurrentPPO, without use_sde)")
        log_std.requires_grad_(False)
        self._set()

    def _on_rollout_start(self) -> None:
        self._set()

    def _set(self) -> None:
        import torch

        progress = min(1.0, self.model.num_timesteps / max(1, self.total))
        log_std: Any = self.model.policy.log_std
        with torch.no_grad():
            log_std.fill_(self.start + (self.final - self.start) * progress)

    def _on_step(self) -> bool:
        return True


class Heartbeat(BaseCallback):
    """Rewrite meta.json's ``wall_time_s`` and ``steps_done`` every ``every`` seconds."""

    def __init__(self, run: Path, meta: dict[str, Any], clock: WallClock, every: float | None = None) -> None:
        super().__init__(verbose=0)
        self.run, self.meta, self.clock = run, meta, clock
        self.every = HEARTBEAT_S if every is None else every
        self._last = time.monotonic()

    def _on_step(self) -> bool:
        now = time.monotonic()
        if now - self._last >= self.every:
            self._last = now
            self.meta.update(wall_time_s=self.clock.total(), steps_done=int(self.num_timesteps))
            write_meta(self.run, self.meta)
        return True


class HashedCheckpoints(CheckpointCallback):
    """``CheckpointCallback`` into ``run/checkpoints`` (prefix ``ckpt``) that hashes what it wrote."""

    def __init__(self, run: Path, meta: dict[str, Any], clock: WallClock, save_freq: int,
                 save_replay_buffer: bool, save_vecnormalize: bool) -> None:
        super().__init__(save_freq, str(run / CHECKPOINTS), "ckpt", save_replay_buffer=save_replay_buffer,
                         save_vecnormalize=False)  # SB3 would pickle it: written as JSON below
        self.run, self.meta, self.clock = run, meta, clock
        self.save_normalization = save_vecnormalize

    def _on_step(self) -> bool:
        result = super()._on_step()
        if self.n_calls % self.save_freq == 0:
            vn = self.model.get_vec_normalize_env()
            if self.save_normalization and vn is not None:
                normalization.write(vn, self.run / checkpoint_files(self.num_timesteps)["vecnormalize"])
            self.meta.update(wall_time_s=self.clock.total(), steps_done=int(self.num_timesteps))
            record_hashes(self.run, self.meta, list(checkpoint_files(self.num_timesteps).values()))
        return result
