"""Paper cuts a new user hit (issue 24): the CLI's flags, plug-in options, a user's run's row, the terminal tables."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from envs.scenarios import paper_scenario
from evaluation import report
from evaluation.leaderboard import rich_table
from evaluation.suites import Suite, SuiteEntry
from harness import cli, scale
from harness.runner import RunConfig, Runner
from policies import registry

ROOT = Path(__file__).resolve().parents[1]


def _suite(*scenarios) -> Suite:
    return Suite("scenarios", 0, "test", tuple(SuiteEntry(s) for s in scenarios))


def _short(**changes):
    return paper_scenario().truncate(0.5, **{"name": "short", **changes})


@pytest.fixture(scope="module")
def runner() -> Runner:
    """nominal-fl on half a second of the paper's scenario: records and rows to render."""
    run = Runner(RunConfig(["nominal-fl"], [_suite(_short())]))
    run.run()
    return run


def _text(renderable, width: int = 120) -> str:
    from rich.console import Console

    console = Console(file=io.StringIO(), width=width, color_system=None)
    console.print(renderable)
    return console.file.getvalue()  # type: ignore[attr-defined]


# --figures

def test_bare_figures_is_all_and_the_default_draws_with_out():
    base = ["--policy", "pid", "--scenario", "paper"]
    assert cli.parse_args([*base, "--figures"]).figures == "all"  # was: "expected one argument"
    assert cli.parse_args(base).figures == "first"
    assert cli.parse_args([*base, "--figures", "none"]).figures == "none"
    helptext = _help()
    assert "bare --figures: all" in helptext and "whenever --out is given" in helptext


def test_figures_without_out_says_none_are_drawn(capsys, tmp_path):
    import yaml

    scenario = tmp_path / "short.yaml"
    scenario.write_text(yaml.safe_dump(_short().as_dict()))
    assert cli.main(["--policy", "nominal-fl", "--scenario", str(scenario), "--quiet", "--figures"]) == 0
    assert "--figures all: figures are drawn into --out DIR/figures/; without --out none are" in capsys.readouterr().out


def _help() -> str:
    import contextlib

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), pytest.raises(SystemExit):
        cli.parse_args(["--help"])
    return " ".join(buf.getvalue().split())


# Plug-ins: the example's command, the name attribute, options

def test_the_examples_docstring_command_sets_pythonpath():
    doc = (ROOT / "examples" / "proportional.py").read_text().split('"""')[1]
    assert "PYTHONPATH=examples lf-evaluate --policy proportional:Proportional" in doc


def test_a_plugins_options_are_literals_passed_to_its_constructor(monkeypatch, tmp_path):
    monkeypatch.syspath_prepend(str(ROOT / "examples"))
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / "two_gains.py").write_text("from proportional import Proportional\n\n\nclass Two(Proportional):\n"
                                           "    def __init__(self, context, k=20.0, limits=(1, 2)):\n"
                                           "        super().__init__(context, k)\n        self.limits = limits\n")
    name = registry.resolve("proportional:Proportional( k = 2 )")
    assert name == "proportional:Proportional(k=2)"
    assert registry.make(name).k == 2 and registry.make("proportional:Proportional").k == 20.0
    assert registry.kind(name) == "user (proportional)"  # the plug-in's own name, beside the spec it was given
    assert registry.is_plugin(name)
    two = cli.resolve_policies("two_gains:Two(k=2.5, limits=[3, 4]),pid")  # commas inside the parentheses
    assert two == ["two_gains:Two(k=2.5, limits=[3, 4])", "pid"] and registry.make(two[0]).limits == [3, 4]
    assert registry.kind(two[0]) == "user (proportional)"
    assert cli.figure_policies("two_gains:Two(k=2.5, limits=[3, 4])", two) == two[:1]  # --figures splits alike


@pytest.mark.parametrize("spec, message", [
    ("proportional:Proportional(kp=2)", r"'proportional:Proportional\(kp=2\)': .*unexpected keyword argument 'kp'"),
    ("proportional:Proportional(2)", "not positional arguments"),
    ("proportional:Proportional(k=__import__('os').getcwd())", "is not a Python literal"),
    ("proportional:Proportional(k=1, k=2)", "given twice"),
    ("proportional:Proportional(k=2", r"written SPEC\(key=value"),
    ("pid(kp=2)", "for a plug-in"),
])
def test_a_bad_plugin_option_is_one_line_naming_it(monkeypatch, spec, message):
    monkeypatch.syspath_prepend(str(ROOT / "examples"))
    with pytest.raises(ValueError, match=message):
        registry.resolve(spec)


# A user's run: its kind, budget, and its whole name in the table

def test_a_users_run_has_the_kind_and_budget_its_meta_records(tmp_path):
    run = tmp_path / "runs" / "ppo_shared_random_s0_20261216-030000"
    run.mkdir(parents=True)
    (run / "meta.json").write_text(json.dumps({"algo": "ppo", "interface": {"action": "accel"}, "steps_done": 50000,
                                               "wall_time_s": 120.0, "provenance": {"cpus": 2}}))
    spec = registry.resolve(f"ppo:{run}")
    try:
        assert registry.kind(spec) == "RL + nominal model"  # was "RL"
        assert registry.training_budget(spec) == "50,000 steps, 2 min on 2 cores"  # was ""
    finally:
        registry.unregister(spec)


def test_the_terminal_table_does_not_cut_a_policys_name(runner):
    rows = [dict(r) for r in next(iter(runner.leaderboards().values()))]
    long = "ppo:runs/ppo_shared_random_s0_20261216"
    rows[0]["policy"] = long
    text = _text(rich_table(rows, "scenarios"), width=100)
    assert long in text and "…" not in text
    assert "score (one episode)" in text and "IQM [95 % CI]" not in text  # one episode is not an IQM


# The per-agent table, the reference for scale, the seeds note

def test_the_per_agent_table_writes_a_missing_estimate_as_a_dash(runner):
    text = _text(report.agent_table(runner.records, "scenarios"), width=160)
    assert "nan" not in text and "–" in text  # nominal-fl forms no b̂


def test_a_small_run_prints_nominal_fl_for_scale():
    line = scale.for_scale(RunConfig(["pid"], [_suite(_short())]))
    assert line is not None and line.startswith("for scale: nominal-fl") and "not recorded" in line
    assert scale.for_scale(RunConfig(["pid", "nominal-fl"], [_suite(_short())])) is None  # it has its own row
    many = _suite(*(_short(name=f"s{k}") for k in range(scale.SCALE_EPISODES + 1)))
    assert scale.for_scale(RunConfig(["pid"], [many])) is None  # not a small run: no extra simulation


def test_fewer_seeds_than_the_committed_table_is_said(tmp_path):
    (tmp_path / "noisy").mkdir()
    (tmp_path / "noisy" / "leaderboard.md").write_text("**noisy** — primary score: ... (commit abc, 2026-12-16, "
                                                      "seeds per noisy scenario: 3)\n\n| # |\n")
    noisy = Suite("noisy", 0, "test", (SuiteEntry(_short(sensor_noise=0.01)),))
    clean = Suite("noisy", 0, "test", (SuiteEntry(_short()),))
    notes = report.seeds_notes(RunConfig(["pid"], [noisy], seeds=1), tmp_path)
    assert len(notes) == 1 and "--seeds 1" in notes[0] and "--seeds 3" in notes[0]
    assert report.seeds_notes(RunConfig(["pid"], [noisy], seeds=3), tmp_path) == []
    assert report.seeds_notes(RunConfig(["pid"], [clean], seeds=1), tmp_path) == []  # noise-free: seeds do not matter
    assert report.committed_seeds("robustness") == 3  # the committed table the README shows


# lf-train: the validation scores as training goes, the final and best at the end

class _StubModel:
    """What ValidationCallback asks of an SB3 model: a logger, save() and no VecNormalize."""

    num_timesteps = 0

    def __init__(self) -> None:
        from stable_baselines3.common.logger import Logger

        self.logger = Logger(None, [])

    def get_vec_normalize_env(self) -> None:
        return None

    def save(self, path: str) -> None:
        Path(path).write_bytes(b"model")


def test_training_prints_each_validation_and_the_final_and_best_scores(tmp_path, monkeypatch):
    import agents.policy
    import agents.validation as validation
    from agents.training import TrainConfig

    scores = iter([(0.5, 0.25), (0.02, 0.0), (0.03, 0.0)])
    monkeypatch.setattr(validation, "validation_score", lambda policy, scenarios: next(scores))
    monkeypatch.setattr(agents.policy, "SB3Policy", lambda *args: None)
    (tmp_path / "meta.json").write_text("{}")
    lines: list[str] = []
    callback = validation.ValidationCallback(TrainConfig(), tmp_path, {}, [_short()], every=1, echo=lines.append)
    callback.model = _StubModel()  # type: ignore[assignment]
    for steps in (0, 1000, 2000):
        callback.num_timesteps = steps
        callback._validate()
    assert lines == ["validation at 0 steps: score 0.5000 rad/s, 25 % diverged  (best so far)",
                     "validation at 1,000 steps: score 0.0200 rad/s, 0 % diverged  (best so far)",
                     "validation at 2,000 steps: score 0.0300 rad/s, 0 % diverged  (best: score 0.0200 rad/s, 0 % "
                     "diverged at 1,000)"]
    assert validation.summary(tmp_path) == [
        "final validation (2,000 steps): score 0.0300 rad/s, 0 % diverged",
        "best validation (1,000 steps): score 0.0200 rad/s, 0 % diverged, kept as best_model.zip (what lf-evaluate "
        "loads); lower is better"]
    assert validation.summary(tmp_path / "no-run") == []  # --eval-freq 0: nothing to say
    assert TrainConfig().print_validation  # lf-train prints them by default


# Figures: zooms on their own axes, references on top, readable labels

@pytest.fixture(scope="module")
def episode():
    """neurorobust on the paper's scenario up to just past its first event (t = 10 s): one zoom to draw."""
    from controllers import make
    from controllers.base import ControlContext
    from evaluation import figures
    from evaluation.rollout import rollout

    scenario = paper_scenario().truncate(10.1, name="to-first-event")
    traj = rollout(make("neurorobust", ControlContext.from_scenario(scenario)), [scenario], [0])
    t = traj.time[: traj.valid_steps[0] + 1]
    return figures._Episode(traj, 0, t, len(t), figures._edges(traj, 0), "neurorobust on to-first-event")


def test_fig3_zooms_its_events_on_axes_of_their_own(episode):
    from evaluation import figures

    fig = figures._fig3(episode)
    shown = [ax for ax in fig.axes if ax.get_visible()]
    assert len(shown) == 3 * len(episode.agents)  # speeds, errors, one zoom (one event edge) per robot
    assert not any(ax.child_axes for ax in fig.axes)  # no inset over an axis (and over its tick labels)
    rows = [set(ax.get_subplotspec().rowspan) for ax in shown]
    zooms = [ax for ax in shown if ax.get_title().startswith("zoom at t = 10 s")]
    assert len(zooms) == len(episode.agents)
    for zoom in zooms:  # a row of its own, under the error axis
        row = set(zoom.get_subplotspec().rowspan)
        assert sum(r == row for r in rows) == 1 and (min(row) - 1) % 3 == 1
    errors = [ax for ax in shown if ax.get_ylabel().startswith("error")]
    for ax in errors:
        peak = max(float(np.max(np.abs(line.get_ydata()))) for line in ax.get_lines()
                   if line.get_label().startswith("e "))
        assert ax.get_ylim()[1] < 1.5 * peak  # was stretched to 2.9 × the peak for the insets


def test_the_target_and_the_reference_path_are_drawn_over_the_data(episode):
    from evaluation import figures

    for fig, reference in ((figures._fig3(episode), "target"), (figures._fig7(episode), "reference")):
        ax = next(ax for ax in fig.axes if any(line.get_label() == reference for line in ax.get_lines()))
        ref = next(line for line in ax.get_lines() if line.get_label() == reference)
        data = [line for line in ax.get_lines() if line.get_label() not in (reference, "event edges")
                and not line.get_label().startswith("_")]  # the second wheel's target is unlabelled
        assert data and all(ref.get_zorder() > line.get_zorder() for line in data)
        assert all(line.get_linewidth() > ref.get_linewidth() for line in data)


def test_fig4_labels_the_estimate_with_its_hat(episode):
    from evaluation import figures

    fig = figures._fig4(episode)
    labels = [t.get_text() for ax in fig.axes for t in ax.get_legend().get_texts()]
    assert r"estimate $\hat{b}$" in labels  # mathtext: the combining hat of "b̂" was not drawn


def test_the_learning_curve_labels_its_log_axis_and_counts_one_seed(tmp_path):
    from evaluation import figures

    history = [{"timesteps": 20000 * k, "score": s, "wall_time_s": 10.0 * k}
               for k, s in enumerate((14.0, 13.5, 12.0, 10.9, 9.1, 10.5))]
    captured = {}
    monkey = pytest.MonkeyPatch()
    monkey.setattr(figures, "_save", lambda fig, path: captured.setdefault("fig", fig) and path)
    try:
        figures.learning_curves({"ppo": [history]}, tmp_path / "curve.png")
    finally:
        monkey.undo()
    fig = captured["fig"]
    fig.canvas.draw()
    ax = fig.axes[0]
    lo, hi = ax.get_ylim()
    ticks = [t for t in ax.get_yticks() if lo <= t <= hi]
    assert len(ticks) >= 3 and all(label.get_text() and "times" not in label.get_text()
                                   for label in ax.get_yticklabels())
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["ppo (1 seed)"]  # was "(1 seeds)"
    figures.learning_curves({"ppo": [history]}, tmp_path / "curve.png")  # and it renders
    assert (tmp_path / "curve.png").stat().st_size > 0
