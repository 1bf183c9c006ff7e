"""The driver's periodic evaluation at the end of a run: shutdown waits for one still
playing, which then makes no call to Ray (a thread calling into Ray after
``ray.shutdown()`` crashed the driver with a SIGSEGV after its summary was written)."""

import threading

import pytest

from learner.app import job as job_module
from learner.app.job import Job
from learner.contract.config import TrainConfig


class _Method:
    def __init__(self, name, calls, answer):
        self.name, self.calls, self.answer = name, calls, answer

    def remote(self, *args):
        self.calls.append(self.name)
        return self.answer


class _Learner:
    def __init__(self, calls):
        self.actor_weights = _Method("actor_weights", calls, (3, {}))
        self.log_evaluation = _Method("log_evaluation", calls, None)


@pytest.fixture
def job(monkeypatch):
    """A Job with a stand-in learner (no Ray), whose evaluation plays until released."""
    release = threading.Event()

    def periodic_eval(cfg, problem, weights):
        release.wait(10)
        return {"eval/attacker/success_rate": 0.5}, {}

    monkeypatch.setattr(job_module, "periodic_eval", periodic_eval)
    monkeypatch.setattr(job_module.ray, "get", lambda ref, **kwargs: ref)
    j = Job.__new__(Job)
    j.cfg = TrainConfig.from_dict({"eval_every": 1})
    j.calls = []
    j.learner = _Learner(j.calls)
    j._evaluation = None
    j._closing = threading.Event()
    j._next_eval = 1
    j.release = release
    return j


def test_an_evaluation_during_the_run_sends_its_row_to_the_learner(job):
    job.evaluate_now(1)
    job.release.set()
    job._evaluation.join(5)
    assert job.calls == ["actor_weights", "log_evaluation"]


def test_shutdown_waits_for_the_evaluation_which_then_calls_ray_no_more(job):
    job.evaluate_now(1)
    assert job._evaluation.is_alive()
    threading.Timer(0.3, job.release.set).start()
    assert job.finish_evaluation(timeout=5)
    assert not job._evaluation.is_alive()
    assert job.calls == ["actor_weights"]  # its row was not sent


def test_an_evaluation_that_outlasts_the_wait_is_reported(job, capsys):
    job.evaluate_now(1)
    assert not job.finish_evaluation(timeout=0.2)
    assert "the evaluation still plays after 0 s" in capsys.readouterr().out
    job.release.set()
    job._evaluation.join(5)
    assert job.calls == ["actor_weights"]


def test_with_no_evaluation_started_there_is_nothing_to_wait_for(job):
    assert job.finish_evaluation(timeout=0.1)
    assert job.calls == []


def test_a_failed_run_waits_for_the_evaluation_before_ray_shuts_down(tmp_path, monkeypatch):
    from learner.app import distributed

    order = []

    class FailingJob:
        def __init__(self, *args):
            pass

        def wait(self, progress):
            raise RuntimeError("the learner died")

        def finish_evaluation(self):
            order.append("finish_evaluation")

    monkeypatch.setattr(distributed, "Job", FailingJob)
    monkeypatch.setattr(distributed, "init_ray", lambda address: True)
    monkeypatch.setattr(distributed.ray, "shutdown", lambda: order.append("ray.shutdown"))
    monkeypatch.setattr(distributed, "scripted_eval", lambda *args: {})
    with pytest.raises(RuntimeError, match="the learner died"):
        distributed.launch(TrainConfig.from_dict({"eval_every": 1}), tmp_path / "run")
    assert order == ["finish_evaluation", "ray.shutdown"]
