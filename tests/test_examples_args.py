"""The MARL examples refuse bad flags in one line before training, and ``policy.pt`` files are checked whole.

Issue 34, minor list: ``--n-envs 0``, ``--n-steps 0``, ``--scenario nope``, ``--seed -1``, ``--out FILE``,
``--frames-per-batch 0``, ``--minibatch 0``, ``--minutes nan/-1``, ``--frames -1`` were accepted (and failed
later in a library's traceback); a pickled ``policy.pt`` gave torch's six-line advice to load it with
``weights_only=False``; a malformed one a bare ``KeyError: 'nets'``; ``output: 'exec'``, an empty network
or complex weights were accepted.
"""

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))

import marl_policy  # noqa: E402
import rllib_ppo  # noqa: E402
import supersuit_ppo  # noqa: E402
import torchrl_mappo  # noqa: E402


@pytest.mark.parametrize("module, argv, message", [
    (supersuit_ppo, ["--n-envs", "0"], "argument --n-envs: must be an integer >= 1, got 0"),
    (supersuit_ppo, ["--n-steps", "0"], "argument --n-steps: must be an integer >= 1"),
    (supersuit_ppo, ["--scenario", "nope"], "argument --scenario: .*nope"),
    (supersuit_ppo, ["--seed", "-1"], "argument --seed: must be an integer >= 0"),
    (supersuit_ppo, ["--minutes", "nan"], "argument --minutes: must be a positive finite number"),
    (supersuit_ppo, ["--minutes", "-1"], "argument --minutes: must be a positive finite number"),
    (torchrl_mappo, ["--frames-per-batch", "0"], "argument --frames-per-batch: must be an integer >= 1"),
    (torchrl_mappo, ["--minibatch", "0"], "argument --minibatch: must be an integer >= 1"),
    (torchrl_mappo, ["--frames", "-1"], "argument --frames: must be an integer >= 1"),
    (torchrl_mappo, ["--critic", "both"], "argument --critic: invalid choice"),
    (rllib_ppo, ["--batch", "0"], "argument --batch: must be an integer >= 1"),
])
def test_a_bad_flag_is_one_line(module, argv, message, capsys):
    import re

    with pytest.raises(SystemExit) as stop:
        module.parse(argv)
    err = capsys.readouterr().err.strip()
    assert stop.value.code == 2 and "\n" not in err and re.search(message, err), err


def test_out_must_be_a_folder(tmp_path, capsys):
    file = tmp_path / "a_file"
    file.write_text("mine")
    with pytest.raises(SystemExit):
        supersuit_ppo.parse(["--out", str(file)])
    assert "is a file, not a folder" in capsys.readouterr().err
    options = supersuit_ppo.parse(["--out", str(tmp_path / "new"), "--scenario", "paper", "--seed", "0"])
    assert options.out == tmp_path / "new" and options.seed == 0


def _policy(tmp_path, **changes):
    f64 = {"dtype": torch.float64}
    nets = {"shared": [("linear", torch.ones(4, 3, **f64), torch.zeros(4, **f64)), ("tanh",),
                       ("linear", torch.ones(2, 4, **f64), torch.zeros(2, **f64))]}
    data = {"format": marl_policy.FORMAT, "nets": nets, "agents": {"leader": "shared", "follower_1": "shared"},
            "interface": dict(marl_policy.LEARNABLE), "output": "clip", "obs_norm": None, "meta": {}}
    data.update(changes)
    for key in [k for k, v in changes.items() if v is _DROP]:
        del data[key]
    path = tmp_path / "policy.pt"
    torch.save(data, path)
    return path


_DROP = object()


def test_a_well_formed_policy_file_loads(tmp_path):
    data = marl_policy.load_policy(_policy(tmp_path))
    assert data["nets"]["shared"][0][1].shape == (4, 3) and data["output"] == "clip"


@pytest.mark.parametrize("changes, message", [
    ({"nets": _DROP}, r"missing \['nets'\]"),
    ({"output": "exec"}, "output must be 'clip' or 'tanh', got 'exec'"),
    ({"nets": {"shared": []}}, "network 'shared' must be a non-empty list of layers"),
    ({"nets": {"shared": [("tanh",)]}}, "needs a linear layer"),
    ({"nets": {"shared": [("linear", torch.ones(2, 3, dtype=torch.complex128), torch.zeros(2))]}},
     "must be a real floating-point tensor"),
    ({"nets": {"shared": [("linear", torch.full((2, 3), float("nan")), torch.zeros(2))]}}, "finite values"),
    ({"nets": {"shared": [("linear", torch.ones(4, 3), torch.zeros(4)), ("linear", torch.ones(2, 5), torch.zeros(2))]}},
     "do not follow the previous width 4"),
    ({"agents": {"leader": "other"}}, "agents must map every robot"),
    ({"interface": {"observation": "nope"}}, "interface:"),
])
def test_a_malformed_policy_file_is_one_line(tmp_path, changes, message):
    with pytest.raises(ValueError, match=message) as err:
        marl_policy.load_policy(_policy(tmp_path, **changes))
    assert "\n" not in str(err.value)


def test_a_pickled_policy_file_is_refused_in_one_line_without_advice_to_unpickle_it(tmp_path):
    path = tmp_path / "policy.pt"
    torch.save({"format": marl_policy.FORMAT, "nets": np.zeros(3)}, path)  # a numpy array: not a plain tensor
    with pytest.raises(ValueError, match="not a policy file of plain tensors .* it is not loaded") as err:
        marl_policy.load_policy(path)
    assert "\n" not in str(err.value) and "weights_only=False" not in str(err.value)


def test_update_readme_refuses_a_garbage_leaderboard_and_a_missing_end_marker(tmp_path, monkeypatch):
    """A garbage CSV was written as "–" cells, and a README without an end marker was left as it was, both silently."""
    monkeypatch.syspath_prepend(str(ROOT / "scripts"))
    import update_readme

    suite = tmp_path / "docs" / "results" / "paper"
    suite.mkdir(parents=True)
    (suite / "leaderboard.csv").write_text("rank,kind,policy,iqm,success_rate\n1,classical,pid,abc,1.0\n")
    with pytest.raises(ValueError, match=r"leaderboard\.csv: line 2 is not a leaderboard row"):
        update_readme.headline_table(tmp_path)
    (suite / "leaderboard.csv").write_text("rank,kind,policy,iqm,success_rate\n1,classical,pid,0.004,1.0\n")
    assert "`pid` 100 % · 0.0040" in update_readme.headline_table(tmp_path)
    with pytest.raises(ValueError, match="the headline table needs one <!-- table:headline --> followed by one"):
        update_readme.updated("intro\n<!-- table:headline -->\nold rows, no end marker\n", tmp_path)
