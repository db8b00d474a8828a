"""Honest learned rows: a model kept at its untrained start (step 0) is not shipped, not offered, not "best learned"."""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

from common.kinds import UNTRAINED, is_learned
from policies import catalog

ROOT = Path(__file__).resolve().parents[1]
UNTRAINED_MODELS = ROOT / "tests" / "data" / "untrained"  # neurorobust-lp+ppo and formation-pid+ppo, as once shipped


def _script(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    return module


def _pretrained(tmp_path: Path, **policies: tuple[int | None, ...]) -> Path:
    """A shipped folder of meta.json files: {policy: (kept step of seed 0, of seed 1, ...)} copied from ppo's."""
    meta = json.loads((catalog.PRETRAINED / "ppo" / "seed0" / "meta.json").read_text())
    root = tmp_path / "pretrained"
    for name, steps in policies.items():
        for k, step in enumerate(steps):
            (root / name / f"seed{k}").mkdir(parents=True)
            kept = None if step is None else {"timesteps": step, "score": 0.1, "failure_rate": 0.0}
            (root / name / f"seed{k}" / "meta.json").write_text(json.dumps({**meta, "kept": kept, "seed": k}))
    return root


def test_no_shipped_model_kept_its_untrained_start() -> None:
    metas = catalog.shipped()
    assert metas and all(catalog.kept_step(m) != 0 for m in metas.values()), \
        [name for name, m in metas.items() if catalog.kept_step(m) == 0]
    assert not catalog.withdrawn() or not set(catalog.withdrawn()) & set(metas)
    for name in catalog.trained_groups(metas):
        assert catalog.is_trained(name)
    for name in ("neurorobust-lp+ppo", "formation-pid+ppo", "pid+ppo@seed1"):  # the three once shipped at step 0
        assert not catalog.is_trained(name)


def test_the_catalog_leaves_out_seeds_kept_at_step_0_and_policies_with_no_trained_seed(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(catalog, "PRETRAINED", _pretrained(tmp_path, mixed=(1000, 0, 2000), zero=(0, 0),
                                                           unrecorded=(None, None)))
    monkeypatch.setattr(catalog, "_WITHDRAWN", {})
    entries = {e.name: e for e in catalog.shipped_entries()}
    assert list(entries["mixed"].members) == ["mixed@seed0", "mixed@seed2"] and "mixed@seed1" not in entries
    assert "zero" not in entries and "zero@seed0" not in entries
    assert "unrecorded" in entries  # no kept step recorded: nothing says it is untrained
    why = catalog.withdrawn()
    assert set(why) == {"mixed@seed1", "zero", "zero@seed0", "zero@seed1"}
    assert "kept.timesteps = 0" in why["zero"] and "not a learned policy" in why["zero"]
    assert entries["mixed"].training.startswith("2 seeds × ") and "(kept 1,000 / 2,000)" in entries["mixed"].training
    assert catalog.is_trained("mixed") and catalog.is_trained("formation:mixed@seed2")
    assert not catalog.is_trained("zero") and not catalog.is_trained("mixed@seed1")


_ASK = """
import json, sys
from pathlib import Path
import policies.catalog as catalog
catalog.PRETRAINED = Path(sys.argv[1])
from policies import registry
out = {"available": registry.available(aliases=False)}
for name in ("neurorobust-lp+ppo", "neurorobust-lp+ppo@seed0"):
    try:
        registry.resolve(name)
        out[name] = "resolved"
    except ValueError as err:
        out[name] = str(err)
print(json.dumps(out))
"""


def test_asking_for_a_withdrawn_model_says_why(tmp_path) -> None:
    shipped = tmp_path / "pretrained"
    shutil.copytree(catalog.PRETRAINED, shipped)
    shutil.copytree(UNTRAINED_MODELS / "neurorobust-lp+ppo", shipped / "neurorobust-lp+ppo")  # as it was shipped
    proc = subprocess.run([sys.executable, "-c", _ASK, str(shipped)], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "neurorobust-lp+ppo" not in out["available"] and "ppo" in out["available"]  # not in `--policy all`
    assert out["neurorobust-lp+ppo"].startswith("policy 'neurorobust-lp+ppo': no shipped seed of neurorobust-lp+ppo "
                                                "kept a trained model")
    assert "keeps its untrained start" in out["neurorobust-lp+ppo@seed0"]


def test_a_run_kept_at_step_0_is_flagged_as_its_base_and_is_not_learned() -> None:
    meta = json.loads((UNTRAINED_MODELS / "neurorobust-lp+ppo" / "seed0" / "meta.json").read_text())
    kind = catalog.kind_of(meta)
    assert kind == f"RL (residual) + nominal model ({UNTRAINED})" and not is_learned(kind)
    assert is_learned("RL (residual) + nominal model") and is_learned("imitation (residual) + nominal model")
    assert catalog.budget(meta).startswith("1,507,328 steps (kept 0), ")
    trained = json.loads((catalog.PRETRAINED / "pid+ppo" / "seed2" / "meta.json").read_text())
    assert catalog.budget(trained).startswith("1,507,328 steps (kept 420,000), ")


def test_ship_model_refuses_a_run_that_kept_step_0(tmp_path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    meta = json.loads((UNTRAINED_MODELS / "neurorobust-lp+ppo" / "seed0" / "meta.json").read_text())
    (run / "meta.json").write_text(json.dumps({**meta, "status": "done", "best": meta["kept"]}))
    with pytest.raises(ValueError, match="kept its untrained start"):
        _script("ship_model").ship(run, "x", dest=tmp_path / "dest")
    assert not (tmp_path / "dest").exists()


def test_no_best_learned_headline_cell_names_a_model_kept_at_step_0(tmp_path) -> None:
    update_readme = _script("update_readme")
    folder = tmp_path / "docs" / "results" / "heldout"
    folder.mkdir(parents=True)
    rows = [(1, "neurorobust-lp+ppo", "RL (residual) + nominal model", "0.0287"),  # an older table's untrained row
            (2, "neurorobust-lp", "neuro-robust", "0.0287"),
            (3, "pid+ppo@seed1", "RL (residual) + nominal model", "0.0400"),
            (4, "nominal-fl+ppo", "RL (residual) + nominal model", "0.0321")]
    lines = ["suite,task,rank,policy,kind,success_rate,iqm"]
    lines += [f'heldout,wheel_speed,{r},{p},"{k}",1.0,{iqm}' for r, p, k, iqm in rows]
    (folder / "leaderboard.csv").write_text("\n".join(lines) + "\n")
    row = next(line for line in update_readme.headline_table(tmp_path).splitlines() if line.startswith("| [heldout]"))
    assert row.rstrip(" |").endswith("`nominal-fl+ppo` 100 % · 0.0321")
    # the committed tables: every "best learned" cell names a shipped, trained model
    for line in update_readme.headline_table().splitlines():
        if line.startswith("| ["):
            learned = line.strip("|").split("|")[-1].strip()
            assert learned == "–" or catalog.is_trained(learned.split("`")[1]), line
