"""An evaluation's progress on stderr: which policy on which suite, episodes done, the rate and the time left.

[`EvaluationProgress`][] is the [`Runner`][harness.runner.Runner]'s ``progress`` callback (``lf-evaluate``
without ``--quiet``).  The runner reports every control step of a batch as ``(label, k, T)``, the label
``"MEMBER on SUITE (N/TOTAL episodes)"`` with N the episodes of that policy done once this batch ends; the
episodes of a batch count as done in proportion to its steps, so the figures move inside a long batch.

On a terminal, one transient rich bar per policy and suite::

    ppo on robustness [ppo@seed1] ━━━━━━╸━━━━━━ 92/186 episodes (49 %), 2.1 episodes/s (12.6 k
    episode-steps/s), 0:00:45 left 0:00:44

Elsewhere (a log file, a batch job), one line every ``every_s`` seconds and one when a policy's suite is
done: ``lf-evaluate: ppo on robustness: 92/186 episodes (49 %), 2.1 episodes/s (12.6 k episode-steps/s),
0:00:45 left``.  The rate is the mean since the policy's first reported step on the suite (the loading of
its later batches' models included).
"""

from __future__ import annotations

import re
import sys
import time
from collections.abc import Callable, Sequence
from typing import IO, Any

from policies import registry

LABEL = re.compile(r"^(?P<member>.+) on (?P<suite>.+) \((?P<after>\d+)/(?P<total>\d+) episodes(?:, (?P<kept>\d+) "
                   r"kept)?\)$")
#: Steps of a batch between two looks at the clock (the callback runs every control step).
EVERY_STEPS = 50


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


def _si(x: float) -> str:
    """``x`` with a unit prefix and a space after it: 2.3 M, 12.6 k, 840, 2.14."""
    for scale, unit in ((1e6, " M "), (1e3, " k ")):
        if x >= scale:
            return f"{x / scale:.1f}{unit}"
    return f"{x:.3g} "


class _Bar:
    """The progress of one policy on one suite."""

    def __init__(self, policy: str, suite: str, total: int, now: float, kept: int = 0) -> None:
        self.policy, self.suite, self.total, self.start = policy, suite, total, now
        self.member = policy
        self.kept = kept  # episodes recorded before this run (--resume): done, but not this run's work
        self.before = kept  # episodes of the finished batches
        self.after = kept  # episodes done once the current batch ends
        self.steps_before = 0.0  # episode-steps of the finished batches
        self.k, self.T = 0, 1
        self.stepping_s = 0.0  # seconds spent stepping the finished batches
        self.finishing_s: list[float] = []  # seconds from a batch's last step to the next batch's first
        self.batch_start = now
        self.last_step: float | None = None  # when the current batch reached its last step

    def advance(self, member: str, after: int, k: int, T: int, now: float) -> None:
        if after != self.after:  # a new batch: the previous one is done (scored, stored, written)
            self.steps_before += (self.after - self.before) * self.T
            if self.last_step is not None:
                self.stepping_s += self.last_step - self.batch_start
                self.finishing_s.append(now - self.last_step)
            self.before, self.after = self.after, after
            self.batch_start, self.last_step = now, None
        self.member, self.k, self.T = member, k, max(T, 1)
        if k >= T and self.last_step is None:
            self.last_step = now

    @property
    def done(self) -> float:
        """Episodes done, the current batch's in proportion to its steps."""
        return self.before + (self.after - self.before) * min(self.k, self.T) / self.T

    def rates(self, now: float) -> tuple[float, float]:
        """(episodes/s, episode-steps/s) of this run since the start (episodes recorded before not counted)."""
        elapsed = max(now - self.start, 1e-9)
        steps = self.steps_before + (self.after - self.before) * self.k
        return (self.done - self.kept) / elapsed, steps / elapsed

    def left_s(self, now: float) -> float:
        """Seconds left: the episode-steps left at the stepping rate, plus each batch's finish (scoring, writing).

        A batch's finish is measured on the batches before it (none yet: as long as a tenth of its stepping).
        """
        stepping = self.stepping_s + ((self.last_step or now) - self.batch_start)
        steps_done = self.steps_before + (self.after - self.before) * min(self.k, self.T)
        if steps_done <= 0 or stepping <= 0:
            return float("inf")
        per_step = stepping / steps_done
        size = max(self.after - self.before, 1)
        steps_left = (self.after - self.before) * (self.T - min(self.k, self.T)) + (self.total - self.after) * self.T
        batches_left = 1 + -(-(self.total - self.after) // size)  # this one's finish, then those to come
        finish = (sum(self.finishing_s) / len(self.finishing_s) if self.finishing_s
                  else 0.1 * size * self.T * per_step)
        since = now - self.last_step if self.last_step is not None else 0.0
        return steps_left * per_step + max(batches_left * finish - since, 0.0)

    @property
    def name(self) -> str:
        return f"{self.policy} on {self.suite}" + (f" [{self.member}]" if self.member != self.policy else "")

    def summary(self, now: float) -> str:
        """What the finished bar says: episodes, wall time, rates."""
        per_s, steps_s = self.rates(now)
        return (f"{int(round(self.done))}/{self.total} episodes in {_clock(now - self.start)}, {_si(per_s)}episodes/s "
                f"({_si(steps_s)}episode-steps/s)")

    def info(self, now: float) -> str:
        """Episodes done of the total, the rates and the time left."""
        per_s, steps_s = self.rates(now)
        left = self.left_s(now)
        eta = _clock(left) if left != float("inf") else "?"
        finishing = ", scoring and writing the batch" if self.last_step is not None else ""
        return (f"{int(self.done)}/{self.total} episodes ({100 * int(self.done) / max(self.total, 1):.0f} %), "
                f"{_si(per_s)}episodes/s ({_si(steps_s)}episode-steps/s){finishing}, {eta} left")


class EvaluationProgress:
    """The runner's ``progress(label, k, T)`` callback, shown on ``stream`` (see the module docstring).

    Args:
        policies: the run's policies (their members are shown under their name).
        stream: where to write (default ``sys.stderr``: stdout keeps the tables).
        interactive: a live bar (True) or lines (False); default: whether ``stream`` is a terminal.
        every_s: seconds between two lines when not interactive.
        clock: seconds (``time.monotonic``; tests pass their own).
    """

    def __init__(self, policies: Sequence[str], stream: IO[str] | None = None, interactive: bool | None = None,
                 every_s: float = 15.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.policy_of = {m: p for p in policies for m in registry.members(p)}
        self.policy_of.update({p: p for p in policies})
        self.stream = stream if stream is not None else sys.stderr
        self.interactive = self.stream.isatty() if interactive is None else interactive
        self.every_s, self.clock = every_s, clock
        self.bar: _Bar | None = None
        self.printed = -float("inf")
        self._rich: Any = None
        self._task: Any = None

    def __enter__(self) -> EvaluationProgress:
        if self.interactive:
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self._rich = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"),
                                  TimeElapsedColumn(), console=Console(file=self.stream), transient=True)
            self._rich.start()
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self._finish(summary=exc_type is None)  # a run stopped (Ctrl-C) does not read as finished
        if self._rich is not None:
            self._rich.stop()

    def __call__(self, label: str, k: int, T: int) -> None:
        """The runner's report: step ``k`` of ``T`` of the batch ``label``."""
        if k % EVERY_STEPS and k != T:
            return
        m = LABEL.match(label)
        if m is None:  # not the runner's label: shown as it is
            member, suite, after, total, kept = label, "", 0, 0, 0
        else:
            member, suite, after, total = m["member"], m["suite"], int(m["after"]), int(m["total"])
            kept = int(m["kept"] or 0)
        policy = self.policy_of.get(member, member)
        now = self.clock()
        bar = self.bar
        if bar is None or (bar.policy, bar.suite, bar.total) != (policy, suite, total) or after < bar.after:
            self._finish()
            bar = self.bar = _Bar(policy, suite, total, now, kept)
            self.printed = now  # the first line once there is a rate to tell
            if self._rich is not None:
                self._task = self._rich.add_task(bar.name, total=max(total, 1), info="")
        bar.advance(member, after, k, T, now)
        if self._rich is not None:
            self._rich.update(self._task, description=bar.name, completed=bar.done, info=bar.info(now))
        elif now - self.printed >= self.every_s:
            self._line(bar, now)

    def _line(self, bar: _Bar, now: float, done: bool = False) -> None:
        name = f"{bar.policy} on {bar.suite}" if done else bar.name
        print(f"lf-evaluate: {name}: {bar.summary(now) if done else bar.info(now)}", file=self.stream, flush=True)
        self.printed = now

    def _finish(self, summary: bool = True) -> None:
        """Close the current bar (a line saying it is done, when not interactive and ``summary``)."""
        bar, self.bar = self.bar, None
        if bar is None:
            return
        if self._rich is not None:
            self._rich.remove_task(self._task)
        elif summary:
            self._line(bar, self.clock(), done=True)
