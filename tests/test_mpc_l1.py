"""The ``mpc`` and ``l1-adaptive`` policies (issue 31): their laws on cases with known answers, and the paper."""

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import lsq_linear

import controllers
from controllers.base import ControlContext
from controllers.l1_adaptive import L1Adaptive
from controllers.mpc import MPC, condensed_cost, input_blocks, unconstrained_gain
from envs.scenarios import Event, load_scenario, paper_scenario
from evaluation.rollout import rollout
from evaluation.scoring import episode_metrics

ROOT = Path(__file__).resolve().parents[1]
DT = 0.01


def random_problem(robots: int, seed: int, spread: float) -> tuple[np.ndarray, np.ndarray]:
    """Errors e₀ and offsets c [rad/s, rad/s²] for ``robots`` robots; ``spread`` large: the box binds."""
    rng = np.random.default_rng(seed)
    return rng.normal(0.0, spread, (robots, 1, 2)), rng.normal(0.0, 10.0 * spread, (robots, 1, 2))


def reference_qp(mpc: MPC, e0: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The same QP solved apart, for one robot, as the bounded least squares it is (scipy's BVLS, an active set).

    Cost Σ_j q‖e_j‖² + ‖a_j‖², e_{j+1} = e_j + Δ a_j, a_j = An τ_lim u_j + c per step, u blocked, |u| ≤ 1.
    """
    N, blocks = int(mpc.opt("horizon")), mpc.blocks
    T = np.zeros((N, len(blocks)))
    T[np.arange(N), np.repeat(np.arange(len(blocks)), blocks)] = 1.0
    expand = np.kron(T, np.eye(2))  # (2N, 2nb): blocks to steps, wheels kept
    accel = np.kron(np.eye(N), mpc.model.An * mpc.context.torque_limit) @ expand  # a = accel u + c
    offset = np.tile(c, N)
    integrate = DT * np.kron(np.tril(np.ones((N, N))), np.eye(2))  # e_{1..N} − e₀
    sq = np.sqrt(mpc.opt("q"))
    M = np.vstack([sq * integrate @ accel, accel])
    m = np.concatenate([sq * (np.tile(e0, N) + integrate @ offset), offset])
    return lsq_linear(M, -m, bounds=(-1.0, 1.0), method="bvls", tol=1e-14).x


def test_blocks_fill_the_horizon_and_the_unconstrained_gain_is_the_lq_one():
    assert input_blocks(20) == (1, 1, 2, 4, 8, 4)
    assert input_blocks(1) == (1,)
    assert sum(input_blocks(37)) == 37
    with pytest.raises(ValueError, match="horizon"):
        input_blocks(0)
    # Unblocked, a long horizon's first move is the infinite-horizon LQ gain of e⁺ = e + Δa, cost Σ q e² + a²:
    # the scalar Riccati equation P = q + P/(1 + PΔ²), i.e. P²Δ² = q(1 + PΔ²), and k = PΔ/(1 + PΔ²).
    q = 150.0
    P = (q * DT**2 + np.sqrt((q * DT**2) ** 2 + 4 * q * DT**2)) / (2 * DT**2)
    k_lq = P * DT / (1 + P * DT**2)
    H, g, _ = condensed_cost(400, q, DT, blocks=(1,) * 400)
    assert np.linalg.solve(H, g)[0] == pytest.approx(k_lq, rel=1e-3)
    assert 9.0 < unconstrained_gain(20, q, DT) < k_lq  # the 0.2 s horizon: a slightly softer gain


def test_mpc_prediction_never_violates_the_torque_limit_and_is_the_qp_optimum():
    context = ControlContext(torque_limit=0.004)  # the robustness suite's tightest limit
    mpc = MPC(context)
    robots = 16
    mpc._reset_state((robots, 1))
    e0, c = random_problem(robots, seed=1, spread=0.5)
    u = mpc.solve(e0, c)[:, 0]
    assert np.all(np.abs(u) <= 1.0)  # every input of every block of the prediction
    assert np.max(np.abs(mpc.unconstrained(e0, c))) > 2.0  # what the limit removed
    bound = 0
    for i in range(robots):
        exact = reference_qp(mpc, e0[i, 0], c[i, 0])
        np.testing.assert_allclose(u[i], exact, atol=1e-5)
        bound += np.any(np.isclose(np.abs(exact), 1.0))
    assert 0 < bound < robots  # constrained robots and free ones


def test_mpc_batched_solve_equals_single_slot_solves():
    context = ControlContext(torque_limit=0.004)
    mpc = MPC(context)
    robots = 12
    mpc._reset_state((robots, 1))
    e0, c = random_problem(robots, seed=2, spread=0.3)
    singles = [MPC(context) for _ in range(robots)]
    for one in singles:
        one._reset_state((1, 1))
    for step in (1.0, 2.0, 1.5):  # the first solve and two warm-started ones
        batched = mpc.solve(e0 * step, c)
        for i, one in enumerate(singles):
            np.testing.assert_array_equal(batched[i], one.solve(e0[i:i + 1] * step, c[i:i + 1])[0])
    assert 0 < mpc.osqp_solves[0] < robots  # constrained slots and free ones


def test_mpc_unconstrained_first_move_is_feedback_linearization_with_the_disturbance_removed():
    mpc = MPC()
    mpc._reset_state((3, 1))
    e0 = np.array([[0.01, -0.02], [0.0, 0.005], [-0.01, 0.0]])[:, None]
    c = np.array([[0.2, -0.1], [0.0, 0.3], [0.1, 0.1]])[:, None]
    u = mpc.solve(e0, c)
    assert list(mpc.osqp_solves) == [0]  # inside the box: the unconstrained optimum is the QP's
    k = unconstrained_gain(20, mpc.opt("q"), DT)
    tau = mpc.model.torque(-c - k * e0)  # τ = An⁻¹(ṙ − b − d̂ − k e)
    np.testing.assert_allclose(u[..., :2] * mpc.context.torque_limit, tau, rtol=1e-9)
    for i in range(3):
        np.testing.assert_allclose(u[i, 0], reference_qp(mpc, e0[i, 0], c[i, 0]), atol=1e-6)


def test_mpc_is_offset_free_under_a_constant_disturbance():
    nominal = load_scenario("nominal").truncate(20.0)
    scenario = nominal.replace(events=(Event(5.0, 20.0, "all", (), (5.0, -3.0)),))
    mpc, fl = rollout(controllers.make("mpc"), [scenario]), rollout(controllers.make("nominal-fl"), [scenario])
    window = (mpc.time >= 15.0) & (mpc.time < 20.0)  # ten observer time constants after the step
    for traj, bound in ((mpc, 0.002), (fl, None)):
        e = (traj.omega[window, 0, 0] - traj.target[window, 0, 0]).astype(float).mean(axis=0)
        if bound is None:
            assert abs(e[0]) > 0.1  # nominal FL keeps d/k
        else:
            assert np.all(np.abs(e) < bound), e
    assert not mpc.failed[0]


def test_l1_predictor_error_is_minus_dt_sigma_on_the_sampled_plant():
    """The known case: z⁺ = z + Δ(b_n(z) + An τ + σ), σ constant, so x̃_{k+1} = −Δσ and σ̂ → p σ."""
    l1 = L1Adaptive()
    sigma = np.array([3.0, -1.5])
    z, r = np.array([[[5.0, 4.0]]]), np.array([[[5.0, 4.0]]])
    limit = l1.context.torque_limit
    last = np.zeros((1, 1, 2))
    errors = []
    for _ in range(400):
        obs = np.concatenate([z, r, np.zeros_like(z), last / limit], axis=-1)
        action = l1.act(obs)
        errors.append(l1.error[0, 0].copy())
        tau = action * limit
        z = z + DT * (l1.model.drift(z) + l1.model.accel(tau) + sigma)
        last = tau
    errors = np.array(errors[1:])  # the first step has no prediction yet
    np.testing.assert_allclose(errors, np.broadcast_to(-DT * sigma, errors.shape), atol=1e-9)
    assert np.all(np.abs(errors) <= DT * np.abs(sigma) + 1e-9)  # the bound |x̃| ≤ Δ max|σ|
    p = np.exp(-l1.opt("a_s") * DT)
    np.testing.assert_allclose(l1.sigma_hat[0, 0], p * sigma, rtol=1e-9)
    # The filter passes σ̂ at DC; the residual (1 − p)σ is what the baseline k leaves: e = −(1 − p)σ/k.
    np.testing.assert_allclose((z - r)[0, 0], (1 - p) * sigma / l1.opt("k"), rtol=1e-3)


@pytest.mark.slow  # end to end, seconds long: the slow tier (.ci/run runs it)
def test_l1_filter_bandwidth_is_the_delay_trade():
    """A wider filter tracks the paper scenario better and loses to measurement delay first."""
    paper = paper_scenario().truncate(40.0)
    delayed = paper.replace(measurement_delay=3)

    def score(omega_c: float, scenario) -> float:
        m = episode_metrics(rollout(controllers.make("l1-adaptive", omega_c=omega_c), [scenario]), 0)
        return float("inf") if m["failed"] else float(m["score"])

    assert score(40.0, paper) < score(10.0, paper)
    assert score(40.0, delayed) > 3 * score(10.0, delayed)


@pytest.fixture(scope="module")
def paper_scores():
    paper = paper_scenario()
    return {name: episode_metrics(rollout(controllers.make(name), [paper]), 0)
            for name in ("mpc", "l1-adaptive", "nominal-fl")}


@pytest.mark.parametrize("name", ["mpc", "l1-adaptive"])
def test_tracks_the_paper_scenario_at_half_of_nominal_fl(paper_scores, name):
    ours, base = paper_scores[name], paper_scores["nominal-fl"]
    assert not ours["failed"]
    assert ours["score"] <= 0.5 * base["score"], (ours["score"], base["score"])


def test_mpc_records_its_solve_times_and_resets_per_episode():
    mpc = controllers.make("mpc")
    paper = paper_scenario().truncate(1.0)
    rollout(mpc, [paper, paper])
    assert len(mpc.solve_seconds) == paper.num_steps and min(mpc.solve_seconds) > 0
    mpc.reset()
    alone = controllers.make("mpc")
    a, b = rollout(mpc, [paper]), rollout(alone, [paper])
    np.testing.assert_allclose(a.tau, b.tau, atol=1e-6 * paper.torque_limit)


def test_formation_over_mpc_runs():
    scenario = load_scenario("formation").truncate(2.0)
    traj = rollout(controllers.make("formation:mpc"), [scenario])
    assert not traj.failed[0]


@pytest.mark.slow
def test_mpc_robustness_suite_within_ten_times_pid():
    """Issue 31: ``--policy mpc --suite robustness`` at most 10× ``--policy pid``, whole processes, same run."""
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    seconds = {}
    for name in ("pid", "mpc"):
        start = time.perf_counter()
        subprocess.run([sys.executable, str(ROOT / "evaluate.py"), "--policy", name, "--suite", "robustness",
                        "--quiet"], check=True, cwd=ROOT, env=env, capture_output=True)
        seconds[name] = time.perf_counter() - start
    assert seconds["mpc"] <= 10 * seconds["pid"], seconds


def test_bad_options_are_one_line_errors():
    with pytest.raises(ValueError, match="horizon"):
        controllers.make("mpc", horizon=2.5)
    with pytest.raises(ValueError, match="one number"):
        controllers.make("mpc", q=np.array([100.0, 200.0]))
    with pytest.raises(ValueError, match="obs_d"):
        controllers.make("mpc", obs_d=0.0)
    with pytest.raises(ValueError, match="omega_c"):
        controllers.make("l1-adaptive", omega_c=0.0)
