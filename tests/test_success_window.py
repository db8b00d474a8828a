"""The success rule of the wheel-speed task: the windowed RMS error after settling, within the band.

A synthetic error signal with a known worst window, the record-level rule (the tolerance recomputed
from the records, no simulation), and the paper's scenario end to end: nominal FL, off by a steady
0.27 rad/s through the disturbance window, fails; the neuro-robust controller passes.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from evaluation import metrics as m
from evaluation.success import succeeded, threshold
from harness.cli import main

DT = 0.01
TIME = np.arange(6001) * DT  # a 60 s episode on the 100 Hz control grid
END = 60.0 + 0.5 * DT
WINDOW = int(round(m.SUCCESS_WINDOW / DT))


def _signal() -> np.ndarray:
    """Errors (T + 1, 2 robots, 2 wheels): a 0.3 rad/s offset on one wheel through [30, 40) s behind a transient."""
    e = np.zeros((TIME.size, 2, 2))
    e[(TIME >= 30) & (TIME < 40), 1, 0] = 0.3
    e[(TIME >= 30) & (TIME < 30.5), 1, 0] = 5.0  # the onset's transient: inside the settling allowance
    e[TIME < 0.8, 0, 1] = 2.0  # the start transient, inside the allowance too
    return e


def test_the_settled_mask_leaves_out_the_allowance_after_the_start_and_every_change() -> None:
    mask = m.settled_mask(TIME, END, [30.0, 40.0], 1.0)
    assert not mask[TIME < 1.0 - 1e-9].any() and mask[(TIME >= 1.0 - 1e-9) & (TIME < 30 - 1e-9)].all()
    assert not mask[(TIME >= 30 - 1e-9) & (TIME < 31 - 1e-9)].any()
    assert not mask[(TIME >= 40 - 1e-9) & (TIME < 41 - 1e-9)].any()
    assert mask.sum() == TIME.size - 3 * WINDOW


def test_the_worst_window_is_the_steady_offset_not_the_transients() -> None:
    e = _signal()
    mask = m.settled_mask(TIME, END, [30.0, 40.0])
    assert m.worst_window_rms(e, mask, WINDOW) == pytest.approx(0.3, abs=1e-12)
    # with no allowance the windows over the transients count: [30, 31) holds 0.5 s of 5 and 0.5 s of 0.3
    no_allowance = m.settled_mask(TIME, END, [30.0, 40.0], 0.0)
    assert m.worst_window_rms(e, no_allowance, WINDOW) == pytest.approx(math.sqrt((25.0 + 0.09) / 2), rel=1e-9)


def test_a_single_spike_outside_the_allowance_counts_over_its_window() -> None:
    e = np.zeros((TIME.size, 1, 2))
    e[np.argmin(np.abs(TIME - 50.0)), 0, 1] = 1.0
    mask = m.settled_mask(TIME, END, [])
    assert m.worst_window_rms(e, mask, WINDOW) == pytest.approx(1.0 / math.sqrt(WINDOW), rel=1e-9)


def test_no_window_straddles_a_masked_stretch_and_none_at_all_is_nan() -> None:
    e = np.ones((TIME.size, 1, 1))
    e[(TIME >= 10) & (TIME < 11), 0, 0] = 100.0
    mask = m.settled_mask(TIME, END, [10.0], 1.0)
    assert m.worst_window_rms(e, mask, WINDOW) == pytest.approx(1.0)  # the 100s sit in the allowance only
    assert math.isnan(m.worst_window_rms(e, np.zeros(TIME.size, bool), WINDOW))
    short = m.settled_mask(TIME[:150], 1.5, [], 1.0)  # 0.5 s settled: shorter than a window
    assert math.isnan(m.worst_window_rms(e[:150], short, WINDOW))


def test_the_windowed_settling_time_is_when_the_last_window_outside_the_band_ends() -> None:
    e = _signal()
    # after the onset at 30 s: a window starting before 30.5 s holds at least one sample of the 5 rad/s
    # transient (RMS ≥ √((25 + 99 · 0.09) / 100) = 0.58), those from 30.5 s on only the 0.3 offset
    assert m.window_settling_time(e, TIME, 30.0, 40.0, 0.31, WINDOW) == pytest.approx(0.5)
    # in a 1 rad/s band up to 3 samples of the transient pass ((3 · 25 + 97 · 0.09) / 100 < 1 < 4 samples')
    assert m.window_settling_time(e, TIME, 30.0, 40.0, 1.0, WINDOW) == pytest.approx(0.47)
    assert m.window_settling_time(e, TIME, 30.0, 40.0, 0.2, WINDOW) == math.inf  # the offset never enters 0.2
    assert m.window_settling_time(e, TIME, 10.0, 30.0, 0.2, WINDOW) == 0.0
    assert math.isnan(m.window_settling_time(e, TIME, 10.0, 10.5, 0.2, WINDOW))


def _record(score: float, window_error: float, ref: float = 7.0) -> dict:
    return {"task": "wheel_speed", "failed": False, "score": score, "window_error": window_error,
            "reference_rms": ref, "scenario_spec": {"omega_max": 100.0}}


def test_the_windowed_error_not_the_episode_rmse_decides() -> None:
    band = threshold(_record(0.0, 0.0))
    assert band == pytest.approx(0.02 * 7.0)
    offset = _record(0.5 * band, 2.0 * band)  # inside the band on average, outside it for a window
    assert not succeeded(offset)
    assert succeeded(offset, tolerance=0.05)  # another tolerance: recomputed from the record
    assert succeeded(_record(0.5 * band, 0.99 * band)) and not succeeded(_record(0.5 * band, 1.01 * band))
    assert not succeeded(_record(0.0, float("nan")))  # no value is no success
    old = _record(0.0, 0.0)
    del old["window_error"]
    with pytest.raises(ValueError, match="no window_error .* re-run"):
        succeeded(old)


def test_on_the_paper_scenario_nominal_fl_fails_and_neurorobust_succeeds(tmp_path: Path) -> None:
    out = tmp_path / "paper"
    assert main(["--policy", "nominal-fl,neurorobust", "--scenario", "paper", "--out", str(out), "--quiet",
                 "--figures", "none"]) == 0
    records = {r["policy"]: r for r in json.loads((out / "results.json").read_text())["records"]
               if r["agent"] == "leader"}
    band = 0.02 * records["nominal-fl"]["reference_rms"]
    assert band == pytest.approx(0.02 * 7.09, rel=1e-2)
    fl, nr = records["nominal-fl"], records["neurorobust"]
    assert fl["score"] < band < fl["window_error"]  # the old rule passed it; its disturbance-window offset fails it
    assert not succeeded(fl) and succeeded(nr) and nr["window_error"] < 0.2 * band
    (rows,) = json.loads((out / "results.json").read_text())["leaderboards"].values()  # the one table
    assert {r["policy"]: r["success_rate"] for r in rows} == {"nominal-fl": 0.0, "neurorobust": 1.0}
