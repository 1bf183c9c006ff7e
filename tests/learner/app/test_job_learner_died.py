"""The driver's advice when the learner dies: whichever call to the learner finds it dead
(the status poll, or an evaluation's weights, a worker's placement, ...), ``Job.wait``
restarts it up to ``runtime.learner_max_restarts`` times, then says how to resume; another
actor's death is not taken for the learner's. No Ray runtime: the job is built without its
actors, its loop and its restart replaced."""

from pathlib import Path
from types import SimpleNamespace

import pytest
import ray

from learner.app.job import Job
from learner.contract.config import TrainConfig


def _job(tmp_path: Path, error: Exception, restarts: int = 0, deaths: int = 10**9) -> Job:
    """A job whose loop raises ``error`` ``deaths`` times, then ends the run."""
    job = Job.__new__(Job)  # no actors: only what wait() reads
    job.out = tmp_path / "run"
    job.cfg = TrainConfig.from_dict({"runtime": {"learner_max_restarts": restarts}})
    job.learner_restarts = []
    job.learner = SimpleNamespace(_actor_id=SimpleNamespace(hex=lambda: "ab12"))
    calls = []

    def loop(progress: bool):
        calls.append(progress)
        if len(calls) <= deaths:
            raise error
        return {"done": True}

    def restart(err):
        record = {"error": "its node died", "seconds": 1.0, "from_checkpoint": True}
        record.update(version_after=3, env_steps_lost=10)
        job.learner_restarts.append(record)
        return record

    job._wait = loop
    job.restart_learner = restart
    return job


def _died(actor_id: str) -> ray.exceptions.ActorDiedError:
    err = ray.exceptions.ActorDiedError()
    err.actor_id = actor_id
    return err


def test_the_learner_dead_in_any_call_gets_the_resume_advice(tmp_path):
    job = _job(tmp_path, _died("ab12"))  # learner_max_restarts 0: no restart
    with pytest.raises(RuntimeError) as err:
        job.wait(progress=False)
    assert f"continue the run with: mpo train --resume {tmp_path / 'run'}" in str(err.value)
    assert job.learner_restarts == [] and "again" not in str(err.value)


def test_the_learner_is_restarted_up_to_its_bound(tmp_path, capsys):
    job = _job(tmp_path, _died("ab12"), restarts=2, deaths=2)  # two deaths: both restarted
    assert job.wait(progress=False) == {"done": True}
    assert len(job.learner_restarts) == 2
    assert "restarted in 1.0 s from its checkpoint of version 3" in capsys.readouterr().out
    job = _job(tmp_path, _died("ab12"), restarts=2, deaths=3)  # a third: the end
    with pytest.raises(RuntimeError) as err:
        job.wait(progress=False)
    assert len(job.learner_restarts) == 2
    assert "died again, after 2 restart(s) (runtime.learner_max_restarts: 2)" in str(err.value)
    assert f"mpo train --resume {tmp_path / 'run'}" in str(err.value)


def test_another_actor_dead_is_not_the_learner(tmp_path):
    with pytest.raises(ray.exceptions.ActorDiedError):
        _job(tmp_path, _died("cd34")).wait(progress=False)
