"""The one batched physics core behind every environment of this project.

``LeaderFollowerCore`` holds B episodes of a chain of N = 1 + followers robots and steps them
all with a single call of the compiled kernel ([`envs.kernel`][]); a single environment is a
batch of one.  It owns one RNG per episode (seeded through `reset`), the scenarios, and
the arrays the kernel works on.  It knows nothing of PettingZoo or Gymnasium.

Threads: a batch of [`PARALLEL_THRESHOLD`][] episodes or more may be stepped by the multi-threaded kernel,
on as many threads as [`set_threads`][] (``lf-evaluate --threads``) or the ``LF_THREADS`` environment
variable say, else on the count [`ThreadChoice`][] measures fastest at run time (``auto``); every choice
gives the same episodes bit for bit.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from envs import kernel
from envs.dynamics import input_matrix
from envs.fields import CONFIG, TRUTH
from envs.memory import check_batch
from envs.params import PARAM_NAMES, PlantParams
from envs.scenarios import Scenario
from envs.tasks import TaskState, get_task

#: A callable drawing one scenario from the episode's RNG (domain randomization).
ScenarioSampler = Callable[[np.random.Generator], Scenario]

#: The ground-truth fields [`LeaderFollowerCore.agent_infos`][] shows (omega, pose, b, lumped, disturbance,
#: params, target), bound once: the single-env step builds these dicts every step.
_INFO_SLICES = (TRUTH.omega, TRUTH.pose, TRUTH.drift, TRUTH.lumped, TRUTH.disturbance, TRUTH.params, TRUTH.target)

#: Batches at least this large may run the multi-threaded kernel (threads cost more than they save below).
PARALLEL_THRESHOLD = 256

#: The environment variable that sets the threads of large batches: a positive integer, or ``auto`` (the default).
THREADS_ENV = "LF_THREADS"
_THREADS: list[int | None] = []  # what set_threads() set, None for auto (empty: LF_THREADS decides)


def max_threads() -> int:
    """The most threads the multi-threaded kernel can use: numba's ``NUMBA_NUM_THREADS`` (the CPUs by default)."""
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)


def parse_threads(value: Any, where: str = THREADS_ENV) -> int | None:
    """A thread setting: a positive integer at most [`max_threads`][], or None for ``auto``/``None``/empty.

    ``ValueError`` naming ``where`` (the flag or the environment variable) and the value otherwise.
    """
    if value is None or (isinstance(value, str) and value.strip().lower() in ("", "auto")):
        return None
    try:
        n = int(str(value).strip())
    except ValueError:
        n = 0
    if n < 1 or isinstance(value, bool | float):
        raise ValueError(f"{where}={value!r}: give a positive number of threads or 'auto'")
    if n > max_threads():
        raise ValueError(f"{where}={value!r}: this machine gives numba at most {max_threads()} threads "
                         f"(NUMBA_NUM_THREADS); give at most that, or 'auto'")
    return n


def set_threads(threads: int | str | None) -> None:
    """Set the threads of every core built after this call: N (1: the single-threaded kernel) or ``auto``.

    ``auto`` measures ([`ThreadChoice`][]) whatever [`THREADS_ENV`][] says; None leaves the choice to
    [`THREADS_ENV`][] again (``auto`` when unset).  ``ValueError`` for a bad value (also the variable's).
    """
    if threads is None:
        _THREADS.clear()
    else:
        _THREADS[:] = [parse_threads(threads, "--threads")]
    threads_setting()  # a bad LF_THREADS is refused now, before anything is simulated


def threads_setting() -> int | None:
    """The thread setting in force: [`set_threads`][]'s, else [`THREADS_ENV`][]'s, else None (``auto``)."""
    return _THREADS[0] if _THREADS else parse_threads(os.environ.get(THREADS_ENV))


class ThreadChoice:
    """The kernel and thread count that step a batch: bit for bit the same episodes whichever is used.

    Below [`PARALLEL_THRESHOLD`][] episodes, the single-threaded (serial) build of the kernel.  From it on,
    numba's multi-threaded (``parallel=True``) build, on N threads when N is set and on the count ``auto``
    measures fastest otherwise: it times [`PROBE`][] steps at each candidate count (1, 2, 4, … and the most
    numba allows), keeps the fastest, and measures again every [`REPROBE`][] steps, so that a machine whose
    cores are taken by other processes falls back to one thread (never below its rate but for the probes).
    On one thread the multi-threaded build steps about twice as fast as the serial one (10 000 episodes:
    ``benchmarks/bench_threads.py``), so it is the one-thread kernel of large batches too.

    Both builds are kept in numba's disk cache; only the first process after a change of [`envs.kernel`][]
    compiles the multi-threaded one (about 30 s of CPU).  Until it is compiled or found on disk a large batch
    steps the serial build, and (unless a count above one was set) this process compiles it only once it has
    spent [`JIT_PAYBACK_S`][] stepping large batches that way (a ski-rental rule: a short evaluation never
    pays the compilation, a long run at most twice the best).  The episodes are independent chunks
    (`envs.kernel._step_impl`): which build and how many threads step them changes no bit.
    """

    PROBE = 3
    """Timed steps per candidate (after one untimed step)."""
    REPROBE = 500
    """Steps between two measurements."""
    JIT_PAYBACK_S = 30.0
    """Seconds of serial stepping (this process, every large batch) before the multi-threaded build is compiled."""
    serial_seconds = 0.0
    """Seconds this process's large batches stepped the serial build while the multi-threaded one was not ready."""
    _ready: bool = False
    """Whether the multi-threaded build is ready in this process (compiled, or loaded from numba's disk cache)."""
    _looked_on_disk: bool = False
    """Whether this process looked for it in numba's disk cache (once: a miss stays a miss until it compiles)."""

    def __init__(self, num_envs: int, setting: int | None = None) -> None:
        from envs import kernel

        self.serial, self.parallel = kernel.step_serial, kernel.step_parallel
        self.large = num_envs >= PARALLEL_THRESHOLD
        """Whether this batch is stepped by the multi-threaded build (once it is ready)."""
        most = max_threads() if self.large else 1
        if setting is not None:
            most = min(most, setting)
        counts = sorted({1, most} | {t for t in (2, 4, 8, 16, 32, 64) if t < most})
        self.candidates = counts if setting is None else [most]
        """Thread counts tried."""
        self.threads = self.candidates[-1] if len(self.candidates) == 1 else 1
        """The count used now."""
        self._compile_at_once = len(self.candidates) == 1 and self.threads > 1  # a count above one was set
        self._plan: list[int] = []
        self._times: dict[int, list[float]] = {}
        self._until_probe = 0  # measure at the first step on the multi-threaded build
        self.history: list[tuple[int, dict[int, float]]] = []
        """(chosen count, {count: median step time [s]}) of every measurement."""

    def _probe_plan(self) -> list[int]:
        return [t for t in self.candidates for _ in range(self.PROBE + 1)]

    @property
    def compiled(self) -> bool:
        """Whether the multi-threaded build is compiled (or loaded from disk) in this process."""
        return ThreadChoice._ready or bool(getattr(self.parallel, "signatures", True))

    def ready(self, args: tuple[np.ndarray, ...]) -> bool:
        """Whether a call of the multi-threaded build with ``args`` compiles nothing (it loads from disk if it can)."""
        if self.compiled:
            return True
        if not ThreadChoice._looked_on_disk:
            from envs import kernel

            ThreadChoice._looked_on_disk = True
            ThreadChoice._ready = kernel.on_disk(self.parallel, args)
        return ThreadChoice._ready

    def _call(self, threads: int, args: tuple[np.ndarray, ...]) -> int:
        """One step of the multi-threaded build on ``threads`` threads (compiled on its first call)."""
        import numba

        numba.set_num_threads(threads)
        bad = self.parallel(*args)
        ThreadChoice._ready = True
        return bad  # type: ignore[no-any-return]

    def step(self, *args: np.ndarray) -> int:
        """One step with the kernel's arguments (the kernel's return value)."""
        if not self.large:
            return self.serial(*args)  # type: ignore[no-any-return]
        if not self._compile_at_once and not self.ready(args):
            t0 = time.perf_counter()
            bad = self.serial(*args)
            ThreadChoice.serial_seconds += time.perf_counter() - t0
            if ThreadChoice.serial_seconds >= self.JIT_PAYBACK_S:
                ThreadChoice._ready = True  # paid: the next step compiles it
            return bad  # type: ignore[no-any-return]
        if not self._plan:
            if len(self.candidates) == 1:
                return self._call(self.threads, args)
            self._until_probe -= 1
            if self._until_probe > 0:
                return self._call(self.threads, args)
            self._plan = self._probe_plan()
        threads = self._plan.pop(0)
        t0 = time.perf_counter()
        bad = self._call(threads, args)
        elapsed = time.perf_counter() - t0
        if len(self._plan) % (self.PROBE + 1) != self.PROBE:  # not the untimed first step of this candidate
            self._times.setdefault(threads, []).append(elapsed)
        if not self._plan:
            medians = {t: float(np.median(v)) for t, v in self._times.items()}
            self.threads = min(medians, key=lambda t: (medians[t], t))
            self.history.append((self.threads, medians))
            self._times, self._until_probe = {}, self.REPROBE
        return bad


def check_action(action: Any, shape: tuple[int, ...], who: str, batch: str | None = None) -> np.ndarray:
    """Validate one action array: real floating dtype, exact shape, finite values.

    Returns it as float64; raises ``ValueError`` naming ``who`` and the problem (and, when
    ``batch`` names the first axis, e.g. ``"env"``, the index of the first bad row).
    """
    if action is None or isinstance(action, dict | str | bytes):
        raise ValueError(f"{who}: action must be an array of shape {shape}, got {type(action).__name__}")
    try:
        arr = np.asarray(action)
    except ValueError as err:  # ragged nested lists
        raise ValueError(f"{who}: action must be an array of shape {shape} ({err})") from None
    if arr.dtype.kind != "f":
        raise ValueError(f"{who}: action must have a floating dtype, got {arr.dtype}")
    if arr.shape != shape:
        raise ValueError(f"{who}: action must have shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        if batch is not None and arr.ndim >= 2:
            row = int(np.flatnonzero(~np.isfinite(arr.reshape(arr.shape[0], -1)).all(axis=1))[0])
            raise ValueError(f"{who}: the action of {batch} {row} contains NaN or inf: {arr[row].tolist()}")
        raise ValueError(f"{who}: action contains NaN or inf: {arr.tolist() if arr.size <= 8 else '...'}")
    return arr.astype(np.float64, copy=False)


class LeaderFollowerCore:
    """B episodes of the leader–follower chain, stepped together.

    Args:
        scenarios: one [`Scenario`][] for every episode, a sequence of B scenarios, or a
            [`ScenarioSampler`][] called with the episode's RNG at every reset.
        num_envs: B, the batch size.
        effort_weight: weight c of the effort penalty in the reward (see [`envs.leader_follower`][]).
        derivative_filter: time constant T_f [s] of the follower's reference-derivative filter.
        nominal: the nominal plant the lumped uncertainty in ``truth`` is measured against
            (Table 1's nominal column).

    All scenarios of a batch share ``followers``, ``control_dt`` and ``physics_dt``.
    Arrays (read them, do not write them): ``obs`` (B, N, 8) float32, ``reward`` (B, N),
    ``truth`` (B, N, 20), ``state`` (B, N, 5), ``config`` (B, 5), ``status`` (B,), ``step_count``
    (B,), ``num_steps`` (B,); meanings in [`envs.kernel`][], named slices in [`envs.fields`][].

    All scenarios of a batch share the task too; what it adds is asked of its [`Task`][envs.tasks.base.Task]
    (``task_def``) and kept in its [`TaskState`][envs.tasks.base.TaskState] (``task_state``, None for the wheel-speed
    task): its fields ``task_obs`` (B, N, F) float32 and truth ``task_truth`` (B, N, K), its placement at
    reset and its sensing and reward after every step; [`observation`][] is then ``obs`` followed by
    ``task_obs``.  For ``task: formation`` ([`envs.tasks.formation`][]) F = 9, K = 8 (also named
    ``formation_obs``, ``formation_truth``), the followers start off their slots and their ``reward`` is
    the formation reward.
    """

    def __init__(self, scenarios: Scenario | Sequence[Scenario] | ScenarioSampler, num_envs: int = 1, *,
                 effort_weight: float = 1e-3, derivative_filter: float = 0.05,
                 nominal: PlantParams | None = None) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if isinstance(scenarios, Scenario):  # refused at once, before a list of B entries or any array exists
            check_batch(scenarios, int(num_envs))
        if not effort_weight >= 0:
            raise ValueError(f"effort_weight must be >= 0, got {effort_weight}")
        if not derivative_filter > 0:
            raise ValueError(f"derivative_filter must be > 0 s, got {derivative_filter}")
        B = int(num_envs)
        self.num_envs = B
        self.effort_weight = float(effort_weight)
        self._sampler: ScenarioSampler | None = None
        if isinstance(scenarios, Scenario):
            self.scenarios = [scenarios] * B
        elif callable(scenarios):
            self._sampler = scenarios
            first = scenarios(np.random.default_rng(0))
            check_batch(first, B)  # before sampling the other B - 1
            self.scenarios = [first, *(scenarios(np.random.default_rng(b)) for b in range(1, B))]
        else:
            self.scenarios = list(scenarios)
            if len(self.scenarios) != B:
                raise ValueError(f"got {len(self.scenarios)} scenarios for {B} episodes")
            check_batch(self.scenarios[0], B)
        first = self.scenarios[0]
        self.followers = first.followers
        self.control_dt = first.control_dt
        self.physics_dt = first.physics_dt
        self.agents = first.agents
        self.task = first.task
        self._check_compatible(self.scenarios)
        N = first.followers + 1
        self.num_robots = N
        self.nominal = nominal if nominal is not None else PlantParams.paper_nominal()
        An = input_matrix(self.nominal)
        self._const = np.array([first.control_dt, first.physics_dt, first.substeps, derivative_filter,
                                effort_weight, An[0, 0], An[0, 1], 0.0])
        E = max(1, max(len(s.events) for s in self.scenarios))
        D = max(s.measurement_delay for s in self.scenarios)
        self.state = np.zeros((B, N, 5))
        self.base = np.zeros((B, N, 5))
        self.events = np.zeros((B, E, kernel.EVENT_COLUMNS + N))
        self.curve = np.zeros((B, 12))
        self.config = np.zeros((B, 5))
        self.key = np.zeros(B, dtype=np.uint64)
        self.step_count = np.zeros(B, dtype=np.int64)
        self.num_steps = np.zeros(B, dtype=np.int64)
        self.status = np.zeros(B, dtype=np.int64)
        self.hist = np.zeros((B, D + 1, N, 2))
        self.filt = np.zeros((B, N, 4))
        self.action = np.zeros((B, N, 2))
        self.obs = np.zeros((B, N, len(kernel.OBS_FIELDS)), dtype=np.float32)
        self.reward = np.zeros((B, N))
        self.truth = np.zeros((B, N, len(kernel.TRUTH_FIELDS)))
        self._rngs: list[np.random.Generator | None] = [None] * B
        # Resets are rare and cheap: one thread (the multi-threaded reset kernel would cost its own JIT).
        self._reset_kernel = kernel.reset_serial
        self.threads = ThreadChoice(B, threads_setting())
        """Which kernel and how many threads step this batch ([`ThreadChoice`][])."""
        self._step_kernel = self.threads.step if self.threads.large else kernel.step_serial
        self._args: tuple[np.ndarray, ...] | None = None
        self._bound: Callable[..., int] | None = None  # what advance() calls with _kernel_args
        self.task_def = get_task(self.task)
        """The batch's task ([`envs.tasks`][])."""
        self.task_state: TaskState | None = self.task_def.bind(self)
        """The task's arrays bound to this core (None: the task adds nothing)."""
        self._before = np.zeros(B, dtype=np.int64)

    def _check_compatible(self, scenarios: Sequence[Scenario]) -> None:
        first = scenarios[0] if len(scenarios) else None
        if all(s is first for s in scenarios):  # one scenario for every episode: checked once
            scenarios = [first] if first is not None else []
        for s in scenarios:
            if (s.followers, s.control_dt, s.physics_dt) != (self.followers, self.control_dt, self.physics_dt):
                raise ValueError(
                    f"scenario {s.name!r} (followers={s.followers}, control_dt={s.control_dt}, physics_dt="
                    f"{s.physics_dt}) cannot share a batch with followers={self.followers}, control_dt="
                    f"{self.control_dt}, physics_dt={self.physics_dt}")
            if s.task != self.task:
                raise ValueError(f"scenario {s.name!r} (task {s.task}) cannot share a batch with task {self.task}")

    @property
    def observation(self) -> np.ndarray:
        """What the robots observe (B, N, F) float32: ``obs``, and the task's ``task_obs`` after it."""
        return self.obs if self.task_state is None else self.task_state.observation

    @property
    def task_obs(self) -> np.ndarray | None:
        """The task's observation fields (B, N, F) float32 (None for the wheel-speed task)."""
        return None if self.task_state is None else self.task_state.obs

    @property
    def task_truth(self) -> np.ndarray | None:
        """The task's ground truth (B, N, K) (None for the wheel-speed task)."""
        return None if self.task_state is None else self.task_state.truth

    @property
    def formation_obs(self) -> np.ndarray | None:
        """[`task_obs`][] by the formation task's name (B, N, 9) float32 ([`envs.fields.FORMATION_OBS`][])."""
        return self.task_obs

    @property
    def formation_truth(self) -> np.ndarray | None:
        """[`task_truth`][] by the formation task's name (B, N, 8) ([`envs.fields.FORMATION_TRUTH`][])."""
        return self.task_truth

    @property
    def terminated(self) -> np.ndarray:
        """(B,) bool: the episode diverged (see ``status``)."""
        return self.status != 0

    @property
    def truncated(self) -> np.ndarray:
        """(B,) bool: the episode reached its scenario's duration without diverging."""
        return (self.step_count >= self.num_steps) & (self.status == 0)

    def ended(self, b: int) -> tuple[bool, bool]:
        """(terminated, truncated) of episode b as Python bools.

        The rule of [`terminated`][] and [`truncated`][] for one episode, without array
        operations: the single-env views' fast path (the array properties cost 3 µs a step).
        """
        running = self.status.item(b) == 0
        return not running, running and self.step_count.item(b) >= self.num_steps.item(b)

    @property
    def time(self) -> np.ndarray:
        """(B,) time of the current observation [s]."""
        return self.step_count * self.control_dt

    def rng(self, b: int) -> np.random.Generator:
        """The RNG of episode b (created from its scenario's seed + b if never seeded)."""
        rng = self._rngs[b]
        if rng is None:
            rng = np.random.default_rng(self.scenarios[b].seed + b)
            self._rngs[b] = rng
        return rng

    def reset(self, indices: Sequence[int] | np.ndarray | None = None,
              seeds: Sequence[int | None] | None = None) -> None:
        """Start new episodes at ``indices`` (all if None), reseeding those given a seed.

        A sampler draws each new scenario from the episode's RNG; the noise key is drawn
        from it too, so ``reset(seeds=...)`` reproduces the episodes exactly.
        """
        idx = np.arange(self.num_envs) if indices is None else np.asarray(indices, dtype=np.int64)
        if seeds is not None and len(seeds) != len(idx):
            raise ValueError(f"got {len(seeds)} seeds for {len(idx)} episodes")
        packed: dict[int, int] = {}  # id of a scenario packed in this reset -> its row
        copies: dict[int, list[int]] = {}  # that row -> the rows of the same scenario, copied from it below
        for n, b in enumerate(idx):
            seed = None if seeds is None else seeds[n]
            if seed is not None:
                self._rngs[b] = np.random.default_rng(seed)
            rng = self.rng(int(b))
            if self._sampler is not None:
                scenario = self._sampler(rng)
                self._check_compatible([scenario])
                self.scenarios[b] = scenario
            self.key[b] = rng.integers(0, 2**63, dtype=np.uint64)
            first = packed.get(id(self.scenarios[b]))
            if first is None or self.task_state is not None:
                self._pack(int(b), self.scenarios[b])
                packed[id(self.scenarios[b])] = int(b)
            else:  # one scenario for many episodes (gym.make_vec of one name): packed once, its rows copied
                copies.setdefault(first, []).append(int(b))
        for first, rows in copies.items():
            for array in (self.base, self.events, self.curve, self.config, self.num_steps):
                array[rows] = array[first]
        mask = np.zeros(self.num_envs, dtype=np.bool_)
        mask[idx] = True
        self._reset_kernel(mask, self.state, self.base, self.events, self.curve, self.config, self.key,
                           self.step_count, self.status, self.hist, self.filt, self.action, self.obs,
                           self.reward, self.truth, self._const)
        if self.task_state is not None:
            self.task_state.reset(idx.astype(np.int64))

    def _pack(self, b: int, s: Scenario) -> None:
        """Write scenario ``s`` into row b of the kernel arrays (growing them if needed)."""
        N = self.num_robots
        if len(s.events) > self.events.shape[1] or s.measurement_delay + 1 > self.hist.shape[1]:
            self._args = None
        if len(s.events) > self.events.shape[1]:
            pad = np.zeros((self.num_envs, len(s.events) - self.events.shape[1], self.events.shape[2]))
            self.events = np.concatenate([self.events, pad], axis=1)
        if s.measurement_delay + 1 > self.hist.shape[1]:
            extra = s.measurement_delay + 1 - self.hist.shape[1]
            self.hist = np.concatenate([self.hist, np.zeros((self.num_envs, extra, N, 2))], axis=1)
        self.base[b] = s.params.as_array()
        self.events[b] = 0.0
        col = {name: c for c, name in enumerate(kernel.EVENT_FIELDS)}
        self.events[b, :, col["start"]] = self.events[b, :, col["end"]] = np.inf  # padding rows are never active
        names = s.agents
        for e, event in enumerate(s.events):
            row = self.events[b, e]
            row[col["start"]], row[col["end"]] = event.start, event.end
            for name in PARAM_NAMES:
                row[col[name]] = np.nan  # unchanged unless the event sets it
            for name, value in event.params:
                row[col[name]] = value
            row[col["dist_R"]], row[col["dist_L"]] = event.disturbance
            row[kernel.EVENT_COLUMNS:] = event.mask(names)
        R, L = float(s.params.R), float(s.params.L)
        self.curve[b, :10] = s.reference.curve(R, L)
        self.curve[b, 10:12] = (R, L)
        self.config[b] = [float(getattr(s, name)) for name in kernel.CONFIG_FIELDS]
        self.num_steps[b] = s.num_steps
        if self.task_state is not None:
            self.task_state.pack(b, s)

    def step(self, action: Any) -> None:
        """Apply normalized actions ``(B, N, 2)`` in [-1, 1] (clipped) for one control step.

        Raises ``ValueError`` (and changes nothing) for a non-float, misshapen or non-finite action.
        """
        self.action[...] = check_action(action, self.action.shape, "batched action")
        if self.advance():
            raise ValueError("batched action contains NaN or inf")

    def advance(self) -> int:
        """Step with the actions already written into ``self.action`` (for the env layers' fast paths).

        Returns the number of robots whose action is not finite; when it is not 0 the step
        was refused and nothing changed (the caller raises the error naming them).
        """
        args = self._kernel_args
        step = self._bound
        if step is None:  # a small batch calls the serial build's compiled function, past numba's type dispatch
            step = self._bound = self._step_kernel if self.threads.large else kernel.entry_point(self._step_kernel,
                                                                                                   args)
        state = self.task_state
        if state is None:
            return step(*args)  # type: ignore[no-any-return]
        self._before[:] = self.step_count
        bad = step(*args)
        if not bad:
            state.sense(np.flatnonzero(self.step_count != self._before))
        return bad  # type: ignore[no-any-return]

    @property
    def _kernel_args(self) -> tuple[np.ndarray, ...]:
        args = self._args
        if args is None:  # rebuilt only when _pack grew an array
            self._bound = None  # the entry point is bound to these arrays' types: bound again
            args = self._args = (self.state, self.base, self.events, self.curve, self.config, self.key,
                                 self.step_count, self.status, self.hist, self.filt, self.action, self.obs,
                                 self.reward, self.truth, self._const)
        return args

    def divergence_reason(self, b: int) -> str:
        """Why episode b terminated, or '' while it runs."""
        i = int(self.status[b]) - 1
        if i < 0:
            return ""
        bound = self.config[b, CONFIG.omega_max]
        return (f"{self.agents[i]} diverged at t = {self.time[b]:.3f} s: a wheel speed became non-finite "
                f"or exceeded omega_max = {bound:g} rad/s; the state is frozen at the last finite step")

    def agent_infos(self, b: int) -> list[dict[str, Any]]:
        """Ground truth of episode b after its last step, one dict per robot (fresh arrays, safe to keep).

        Keys: ``time`` [s]; ``omega`` true wheel speeds (2,) [rad/s]; ``pose`` (x, y, θ) [m, m, rad];
        ``b`` true drift b(ω) of docs/model.md §1 (2,) [rad/s²]; ``lumped`` the mean lumped uncertainty
        ω̇ − An·τ over the last control step (2,) [rad/s²] (at reset b(ω) + d: no torque applied
        yet); ``disturbance`` (2,) [rad/s²]; ``params`` the true (M, d, R, L, J) (5,) in
        [`PARAM_NAMES`][envs.params.PARAM_NAMES] order; ``target`` what the robot must track (2,) [rad/s]
        (the reward's target); the task's info key (``formation`` for the formation task), the robot's
        row of ``task_truth`` (K,); and, once the episode terminated, ``diverged`` with the reason.  Only
        the oracle and the scoring may read it: policies under evaluation must not.
        """
        rows = self.truth[b].copy()
        t = self.step_count.item(b) * self.control_dt
        om, po, dr, lu, di, pa, ta = _INFO_SLICES
        infos = [{"time": t, "omega": r[om], "pose": r[po], "b": r[dr], "lumped": r[lu], "disturbance": r[di],
                  "params": r[pa], "target": r[ta]} for r in rows]
        key = self.task_def.info_key
        if self.task_state is not None and key is not None:
            for info, row in zip(infos, self.task_state.truth[b].copy(), strict=True):
                info[key] = row
        if self.status.item(b):
            reason = self.divergence_reason(b)
            for info in infos:
                info["diverged"] = reason
        return infos
