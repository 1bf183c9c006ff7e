"""The driver's advice when the learner dies: whichever call to the learner finds it dead
(the status poll, or an evaluation's weights, a worker's placement, ...), ``Job.wait``
says how to resume; another actor's death is not taken for the learner's. No Ray runtime:
the job is built without its actors and its loop replaced."""

from pathlib import Path
from types import SimpleNamespace

import pytest
import ray

from learner.app.job import Job


def _job(tmp_path: Path, error: Exception) -> Job:
    job = Job.__new__(Job)  # no actors: only what wait() reads
    job.out = tmp_path / "run"
    job.learner = SimpleNamespace(_actor_id=SimpleNamespace(hex=lambda: "ab12"))

    def loop(progress: bool):
        raise error

    job._wait = loop
    return job


def _died(actor_id: str) -> ray.exceptions.ActorDiedError:
    err = ray.exceptions.ActorDiedError()
    err.actor_id = actor_id
    return err


def test_the_learner_dead_in_any_call_gets_the_resume_advice(tmp_path):
    with pytest.raises(RuntimeError) as err:
        _job(tmp_path, _died("ab12")).wait(progress=False)
    assert f"continue the run with: mpo train --resume {tmp_path / 'run'}" in str(err.value)


def test_another_actor_dead_is_not_the_learner(tmp_path):
    with pytest.raises(ray.exceptions.ActorDiedError):
        _job(tmp_path, _died("cd34")).wait(progress=False)
