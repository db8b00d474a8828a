"""The run's figures and tables as a reader sees them: one palette, axes from the data, no empty promises.

Each figure is drawn from a small synthetic records set and caught before it is written
(``figures._save`` replaced), so a test reads its artists: colours, legends, axis limits, panels.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from evaluation import analysis, figures, paired, robustness_scores
from evaluation.leaderboard import code, markdown, table
from evaluation.palette import COLORS, MARKERS, Palette
from evaluation.suites import ROBUSTNESS_GRID

SPEC = {"omega_max": 100.0, "params": {"L": 0.0975}}
KINDS = {"pid": "classical", "neurorobust": "neuro-robust", "ppo": "RL + nominal model", "oracle": "oracle"}
UNITS = {k: v[1] for k, v in ROBUSTNESS_GRID.items()}


def _rec(policy: str, score: float, *, failed: bool = False, h: str = "s0", seed: int = 0, suite: str = "robustness",
         dimension: str | None = None, value: float | None = None) -> dict[str, Any]:
    return {"policy": policy, "member": policy, "kind": KINDS.get(policy, "classical"), "suite": suite,
            "task": "wheel_speed", "scenario": h, "scenario_hash": h, "seed": seed, "agent": "leader",
            "failed": failed, "score": float("nan") if failed else score, "reference_rms": 7.0,
            "window_error": float("nan") if failed else score,
            "episode_collisions": 0, "scenario_spec": SPEC, "dimension": dimension, "value": value,
            "metrics": {"rmse_mean": score, "peak_error": [0.0, 0.0], "control_energy": 0.0,
                        "torque_variation": [0.0, 0.0]}}


def _robustness(diverge: bool = False) -> list[dict[str, Any]]:
    """Four policies on two axes (three sweep points each); ``diverge``: ppo diverges at the last mass point."""
    out = []
    for axis in ("mass_scale", "measurement_delay"):
        for j, v in enumerate(ROBUSTNESS_GRID[axis][0][:3]):
            for k, policy in enumerate(("pid", "neurorobust", "ppo", "oracle")):
                failed = diverge and policy == "ppo" and axis == "mass_scale" and j == 2
                bad = policy == "pid" and axis == "measurement_delay" and j == 2  # bounded, does not track
                out.append(_rec(policy, 5.0 if bad else 0.001 * (k + 1) * (j + 1), failed=failed,
                                h=f"{axis}{v}", dimension=axis, value=v))
    return out


@pytest.fixture
def drawn(monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    """The figures drawn, by file name, instead of written."""
    caught: dict[str, Any] = {}

    def save(fig: Any, path: Path) -> Path:
        fig.canvas.draw()  # lay it out, as savefig would (legend and axes positions)
        caught[Path(path).name] = fig
        return Path(path)

    monkeypatch.setattr(figures, "_save", save)
    return caught


def _line_styles(fig: Any) -> dict[str, tuple[str, str]]:
    """Every labelled line of ``fig`` (its legends' proxies included): label → (colour, marker)."""
    from matplotlib.colors import to_hex

    lines = [(line.get_label(), line) for ax in fig.axes for line in ax.get_lines()]
    lines += [(text.get_text(), handle) for legend in fig.legends + [ax.get_legend() for ax in fig.axes
                                                                     if ax.get_legend()]
              for text, handle in zip(legend.get_texts(), legend.legend_handles, strict=True)
              if hasattr(handle, "get_marker")]
    return {name: (to_hex(line.get_color()), line.get_marker()) for name, line in lines
            if not name.startswith("_") and "diverged" not in name}


def _legend_texts(fig: Any) -> list[str]:
    legends = fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    return [t.get_text() for legend in legends for t in legend.get_texts()]


# The palette ------------------------------------------------------------------------------------------------

def test_a_policy_keeps_its_colour_and_marker_across_the_figures_of_a_run(drawn: dict[str, Any]) -> None:
    records = _robustness()
    palette = Palette(["pid", "neurorobust", "ppo", "oracle", "dob"])  # the run's policies
    figures.robustness_curves(records, Path("out"), UNITS, palette)
    # the profile shows a subset, in the table's order: the colours stay the policies'
    figures.performance_profiles(records, "robustness", Path("out/profile.png"), ["ppo", "oracle", "pid"],
                                 palette, resamples=20)
    figures.robustness_success(records, Path("out/success.png"), ROBUSTNESS_GRID, ["oracle", "ppo", "neurorobust",
                                                                                   "pid"], palette=palette)
    rows = table(records, "robustness", KINDS)
    figures.leaderboard_dots(rows, "robustness", Path("out/dots.png"), palette)
    seen: dict[str, set[tuple[str, str]]] = {}
    for name in ("robustness_mass_scale.png", "profile.png", "success.png"):
        for policy, style in _line_styles(drawn[name]).items():
            seen.setdefault(policy.rstrip("*"), set()).add(style)
    from matplotlib.collections import PathCollection
    from matplotlib.colors import to_hex

    dots = drawn["dots.png"].axes[0]
    labels = [t.get_text().rstrip("*") for t in dots.get_yticklabels()]
    points = [c for c in dots.collections if isinstance(c, PathCollection)]  # one scatter per policy
    by_y = {int(round(c.get_offsets()[0][1])): to_hex(c.get_facecolor()[0]) for c in points}
    for y, policy in enumerate(labels):
        seen.setdefault(policy, set()).add((by_y[y], palette.marker(policy)))
    assert set(seen) == {"pid", "neurorobust", "ppo", "oracle"}
    for policy, styles in seen.items():
        assert styles == {(palette.color(policy), palette.marker(policy))}, policy


def test_the_palette_is_dealt_from_the_sorted_names_and_tells_25_policies_apart() -> None:
    names = [f"policy-{i:02d}" for i in range(25)]
    palette, shuffled = Palette(names), Palette(reversed(names + names[:3]))
    assert all(palette[n] == shuffled[n] for n in names)  # neither order nor repeats move a colour
    pairs = {(palette.color(n), palette.marker(n)) for n in names}
    assert len(pairs) == 25
    colours = [palette.color(n) for n in names]
    assert all(a != b for a, b in zip(colours, colours[1:], strict=False))  # sorted neighbours differ in hue
    assert len(set(COLORS)) == 20 and len(MARKERS) == 7
    with pytest.raises(KeyError, match="not among"):
        palette["unknown"]


# The per-axis curves -------------------------------------------------------------------------------------------

def test_the_per_axis_plot_says_diverged_only_where_an_episode_diverged(drawn: dict[str, Any]) -> None:
    figures.robustness_curves(_robustness(diverge=False), Path("out"), UNITS)
    for fig in drawn.values():
        texts = _legend_texts(fig) + [ax.get_title() for ax in fig.axes]
        assert not any("diverged" in t for t in texts)
    drawn.clear()
    figures.robustness_curves(_robustness(diverge=True), Path("out"), UNITS)
    mass, delay = drawn["robustness_mass_scale.png"], drawn["robustness_measurement_delay.png"]
    assert any("diverged" in t for t in _legend_texts(mass)) and "diverged" in mass.axes[0].get_title()
    assert not any("diverged" in t for t in _legend_texts(delay) + [delay.axes[0].get_title()])


def test_the_per_axis_legend_covers_no_data(drawn: dict[str, Any]) -> None:
    figures.robustness_curves(_robustness(), Path("out"), UNITS)
    fig = drawn["robustness_mass_scale.png"]
    (ax,) = fig.axes
    assert ax.get_legend() is None and len(fig.legends) == 1
    legend, frame = fig.legends[0].get_window_extent(), ax.get_window_extent()
    assert legend.x0 >= frame.x1 - 1  # right of the axes, not over them


# The dot plot ----------------------------------------------------------------------------------------------

def _row(policy: str, rate: float, low: float, high: float) -> dict[str, Any]:
    return {"policy": policy, "task": "wheel_speed", "success_rate": rate, "success_ci": [low, high],
            "iqm": 0.01, "iqm_ci": [0.008, 0.012]}


@pytest.mark.parametrize("rates", [[(1.0, 1.0, 1.0), (0.97, 0.95, 0.99), (0.89, 0.85, 0.93)],
                                   [(1.0, 1.0, 1.0), (0.31, 0.2, 0.4)], [(1.0, 1.0, 1.0)]])
def test_the_success_axis_spans_the_data_and_not_more(drawn: dict[str, Any], rates: list[tuple]) -> None:
    rows = [_row(f"p{i}", *r) for i, r in enumerate(rates)]
    figures.leaderboard_dots(rows, "s", Path("out/dots.png"))
    lo, hi = drawn["dots.png"].axes[0].get_xlim()
    values = [100 * v for r in rates for v in r]
    assert lo < min(values) and hi > 100 and hi <= 102  # every point and whisker inside
    start = min(min(values), 90.0)  # all at 100 %: still an axis of 10 points, not a sliver
    assert lo >= start - 7 and hi - lo <= 100 - start + 10  # 89–100 % is not squashed into 0–100


# The success curves -----------------------------------------------------------------------------------------

def test_success_curves_show_every_line_at_100_percent_and_label_their_axis(drawn: dict[str, Any]) -> None:
    policies = ["oracle", "neurorobust", "ppo", "pid"]
    figures.robustness_success(_robustness(), Path("out/success.png"), ROBUSTNESS_GRID, policies)
    fig = drawn["success.png"]
    mass = next(ax for ax in fig.axes if ax.get_title().startswith("mass_scale"))
    heights = {line.get_label(): tuple(line.get_ydata()) for line in mass.get_lines()}
    assert len(heights) == 4 and len(set(heights.values())) == 4  # all at 100 %, none hidden under another
    assert all(abs(y - 100) <= figures.SUCCESS_SPREAD / 2 for ys in heights.values() for y in ys)
    assert mass.get_ylabel() == "success [%]"
    assert sorted(t.rstrip("*") for t in _legend_texts(fig)) == sorted(policies)


# Fig. 3 ---------------------------------------------------------------------------------------------------

def test_fig3_has_no_zoom_band_without_events() -> None:
    from controllers import make
    from controllers.base import ControlContext
    from envs.scenarios import paper_scenario
    from evaluation.rollout import rollout

    scenario = paper_scenario().truncate(1.0, name="before-the-events")
    assert not scenario.events
    traj = rollout(make("nominal-fl", ControlContext.from_scenario(scenario)), [scenario], [0])
    t = traj.time[: traj.valid_steps[0] + 1]
    episode = figures._Episode(traj, 0, t, len(t), figures._edges(traj, 0), "nominal-fl on before-the-events")
    fig = figures._fig3(episode)
    assert len(fig.axes) == 2 * len(episode.agents)  # speeds and errors per robot, no row of empty zooms
    assert "zoom" not in fig.get_suptitle()


# The tables -------------------------------------------------------------------------------------------------

def test_the_per_axis_table_keeps_the_main_tables_order_and_rank() -> None:
    records = _robustness()
    rows = table(records, "robustness", KINDS)
    ranks = {r["policy"]: r["rank"] for r in rows}
    result = analysis.analyses(records, {"robustness": rows}, {"robustness": None})
    axes = result["robustness_scores"]
    assert [r["policy"] for r in axes] == [r["policy"] for r in rows]
    assert all(r["rank"] == ranks[r["policy"]] for r in axes)
    by_overall = robustness_scores.table(records, KINDS, ROBUSTNESS_GRID)
    assert [r["policy"] for r in by_overall] != [r["policy"] for r in rows]  # the case the order is about
    text = robustness_scores.markdown(axes, ROBUSTNESS_GRID, ranked=True)
    numbered = [line.split(" | ")[:2] for line in text.splitlines() if line.startswith("| ") and "`" in line]
    assert numbered == [[f"| {r['rank']}", code(r["policy"] + ("*" if r["policy"] == "oracle" else ""))]
                        for r in rows]
    assert "main table's order" in text


def test_policy_names_in_the_markdown_tables_are_code() -> None:
    records = [_rec(p, 0.001 * (k + 1), h=f"h{e}", suite="s") for k, p in enumerate(("pid", "nominal-fl+ppo"))
               for e in range(6)]
    rows = table(records, "s", KINDS)
    md = markdown(rows, "s")
    body = [line for line in md.splitlines() if line.startswith("| 1 ") or line.startswith("| 2 ")]
    assert len(body) == 4 and all(line.split(" | ")[1] in ("`pid`", "`nominal-fl+ppo`") for line in body)
    comparisons = [paired.compare(records, "s", "pid", "nominal-fl+ppo")]
    assert "| `pid` | `nominal-fl+ppo` |" in paired.markdown(comparisons, "s")
    assert code("`already`") == "`already`" and code("a`b") == "`` a`b ``"
    assert code("oracle*") == "`oracle*`"

