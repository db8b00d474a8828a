"""A half-written last line of an Optuna journal is dropped, the finished trials kept (issue 34, item 13)."""

from pathlib import Path

import optuna
import pytest
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend

from agents.tuning import drop_torn_tail


def _study(journal: Path) -> optuna.Study:
    storage = JournalStorage(JournalFileBackend(str(journal)))
    return optuna.create_study(study_name="s", storage=storage, load_if_exists=True)


@pytest.mark.parametrize("torn", [b'{"op_code": 5, "worker_id": "w", "trial_id"', b'{"op_code": 5, "wor\n'])
def test_a_torn_last_line_is_dropped_and_the_trials_before_it_kept(tmp_path, torn):
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    journal = tmp_path / "journal.log"
    _study(journal).optimize(lambda t: t.suggest_float("x", 0, 1), n_trials=2)
    whole = journal.read_bytes()
    with open(journal, "ab") as f:
        f.write(torn)  # the search was killed while this op was being written
    assert drop_torn_tail(journal) == len(torn)
    assert journal.read_bytes() == whole
    study = _study(journal)
    study.optimize(lambda t: t.suggest_float("x", 0, 1), n_trials=1)  # appends after a whole line
    assert [t.state for t in _study(journal).trials] == [optuna.trial.TrialState.COMPLETE] * 3
    assert drop_torn_tail(journal) == 0  # a journal ending with a whole op is left as it is


def test_an_empty_or_missing_journal_is_left_alone(tmp_path):
    assert drop_torn_tail(tmp_path / "none.log") == 0
    (tmp_path / "empty.log").write_bytes(b"")
    assert drop_torn_tail(tmp_path / "empty.log") == 0
