"""The asymmetric critic (interface ``privileged``): the critic reads the ground truth, the actor cannot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from envs.fields import CONFIG, TRUTH
from envs.interface import PRIVILEGED, CoreInterface, Interface, privileged_features
from envs.scenarios import paper_scenario


def test_the_privileged_fields_are_the_ground_truth_last_in_the_observation():
    from envs.core import LeaderFollowerCore

    it = Interface(observation="tracking", action="accel", privileged=True)
    assert it.obs_dim() == Interface(observation="tracking").obs_dim() + PRIVILEGED
    start, stop = it.privileged_columns()
    assert (start, stop) == (it.obs_dim() - PRIVILEGED, it.obs_dim())
    core = LeaderFollowerCore(paper_scenario().truncate(40.0), 2)
    core.reset(seeds=[0, 1])
    io = CoreInterface(it, core)
    io.start()
    for _ in range(3500):  # into the disturbance window (30–40 s): ξ and d are not zero
        io.apply(np.zeros((2, 2, 2)))
        core.advance()
        out = io.observe()
    got = out[..., start:stop].astype(float)
    np.testing.assert_allclose(got[..., 0:2] * it.accel_scale, core.truth[..., TRUTH.lumped], rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(got[..., 2:4] * it.accel_scale, core.truth[..., TRUTH.disturbance], rtol=1e-5,
                               atol=1e-4)
    np.testing.assert_allclose(got[..., 4:6], core.truth[..., TRUTH.target] - core.truth[..., TRUTH.omega],
                               atol=1e-6)
    assert np.abs(got[..., 2:4]).max() > 0.01  # the disturbance is on
    np.testing.assert_allclose(got[0, 0, 6], np.log(core.truth[0, 0, TRUTH.params][0] / 2.2), atol=1e-6)
    limit = np.log(core.config[:, CONFIG.torque_limit] / 0.05)
    np.testing.assert_allclose(got[..., 13], np.broadcast_to(limit[:, None], got.shape[:2]), atol=1e-6)
    assert privileged_features(core.truth, core.config, it.accel_scale).shape == (2, 2, PRIVILEGED)


def test_privileged_is_refused_where_it_has_no_meaning():
    with pytest.raises(ValueError, match="interface privileged needs observation: tracking"):
        Interface(privileged=True)
    with pytest.raises(ValueError, match="interface privileged must be true or false"):
        Interface(observation="tracking", privileged="yes")
    with pytest.raises(ValueError, match="interface privileged is for the wheel-speed task"):
        Interface(observation="tracking", privileged=True).obs_dim("formation")
    from agents.training import TrainConfig, _plan

    with pytest.raises(ValueError, match="asymmetric critic: it needs ppo or a2c"):
        _plan(TrainConfig(algo="sac", interface={"observation": "tracking", "privileged": True}))


def test_the_actor_cannot_read_the_critics_fields_and_is_scored_as_trained(tmp_path: Path):
    """Trained with the privileged fields: the actor's output (predict and the numpy actor) is the same whatever
    they hold, the critic's is not; the loaded model evaluates through the usual path (the fields left zero)."""
    import torch

    from agents.asymmetric import AsymmetricActorCriticPolicy, MaskedFlatten
    from agents.inference import numpy_actor
    from agents.loading import load_policy
    from agents.training import TrainConfig, train

    run = train(TrainConfig(algo="ppo", timesteps=128, n_envs=2, out=tmp_path, name="asym", eval_freq=0,
                            checkpoint_freq=0, progress_bar=False, tensorboard=False, residual="nominal-fl",
                            interface={"observation": "tracking", "action": "accel", "reward": "log",
                                       "privileged": True},
                            hyperparams={"n_steps": 64, "batch_size": 64, "n_epochs": 2}))
    policy = load_policy("asym", run)
    model = policy.model
    assert type(model.policy) is AsymmetricActorCriticPolicy
    assert type(model.policy.pi_features_extractor) is MaskedFlatten
    start, stop = model.policy.hidden
    dim = model.observation_space.shape[0]
    assert stop - start == PRIVILEGED and dim == stop + 2  # the residual's base action after them
    rng = np.random.default_rng(0)
    x = rng.normal(size=(32, dim)).astype(np.float32)
    y = x.copy()
    y[:, start:stop] = rng.normal(scale=5.0, size=(32, stop - start))
    a_x, _ = model.predict(x, deterministic=True)
    a_y, _ = model.predict(y, deterministic=True)
    np.testing.assert_array_equal(a_x, a_y)
    with torch.no_grad():  # the critic does read them (trained two epochs: its weights on them are not zero)
        v_x = model.policy.predict_values(torch.as_tensor(x)).numpy()
        v_y = model.policy.predict_values(torch.as_tensor(y)).numpy()
    assert np.abs(v_x - v_y).max() > 1e-6
    actor = numpy_actor(model)
    assert actor is not None and actor.layers[0][0] == "mask"
    np.testing.assert_allclose(actor(y), a_x, rtol=0, atol=1e-6)
    from evaluation.rollout import rollout  # the evaluation path: no truth reaches the actor

    traj = rollout(policy, [paper_scenario().truncate(2.0)], [0])
    assert not traj.failed.any() and np.isfinite(traj.omega).all()
