"""``mpo serve``'s Ray Serve application on the session's Ray: a policy exported from a
run answers ``Act`` as onnxruntime does in process, plays evaluation episodes through
``Act`` with the same counts as the evaluation's numpy actors on the same seeds, and
scales to two replicas."""

from __future__ import annotations

import numpy as np
import pytest

from learner.app.serial import SerialTrainer
from learner.contract.config import TrainConfig
from learner.eval.matchup import Side, load_side, play
from learner.serve.export import export_run
from learner.serve.policies import PolicySet, read_bundle
from learner.serve.remote import PolicyClient, RemoteActor

pytestmark = [pytest.mark.ray, pytest.mark.slow]
TOKEN = "t0ken"
EPISODES = 12  # per side: each step of a remote episode is one Act call through Ray Serve


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    run = tmp_path_factory.mktemp("run")
    cfg = TrainConfig.from_dict(
        {"env": "usv", "scenes": 1, "steps": 3000, "steps_per_round": 1000, "eval_episodes": 0}
    ).with_algo_defaults()
    SerialTrainer(cfg, run, progress=False).train()
    out = tmp_path_factory.mktemp("export")
    export_run(run, out)
    return run, out


@pytest.fixture(scope="module")
def served(ray_session, exported):
    from ray import serve

    from learner.serve import app

    _, out = exported
    port = app.deploy(app.application(read_bundle(out), TOKEN, port=0))
    client = PolicyClient(f"127.0.0.1:{port}", TOKEN)
    yield client
    client.close()
    app.undeploy()
    serve.shutdown()


def test_act_answers_as_onnxruntime_in_process(served, exported):
    _, out = exported
    policies = PolicySet(read_bundle(out))
    obs = np.random.default_rng(0).standard_normal((64, 13)).astype(np.float32)
    for pid in ("attacker", "defender"):
        action, dist = served.act(pid, obs)
        expected, expected_dist = policies.run(pid, obs)
        np.testing.assert_array_equal(action, expected)
        np.testing.assert_array_equal(dist, expected_dist)
    assert served.status() == "SERVING"


def test_served_policy_plays_episodes_with_the_evaluation_counts(served, exported):
    run, _ = exported
    side = load_side(str(run))
    for agent, other in (("attacker", "defender"), ("defender", "attacker")):
        sides = {agent: side, other: Side("scripted")}
        local = play("usv", {}, sides, EPISODES, seed=0)
        remote = play(
            "usv", {}, sides, EPISODES, seed=0, make_actor=lambda pid, _: RemoteActor(served, pid)
        )
        for a in sides:
            assert remote[a].successes == local[a].successes
            assert remote[a].outcomes == local[a].outcomes
            assert remote[a].return_sum == pytest.approx(local[a].return_sum, rel=1e-4)


def test_two_replicas(served, exported):
    from ray import serve

    from learner.serve import app

    _, out = exported
    port = app.deploy(app.application(read_bundle(out), TOKEN, port=0, replicas=2))
    status = serve.status().applications[app.APP_NAME].deployments["Policies"]
    assert status.replica_states.get("RUNNING") == 2
    client = PolicyClient(f"127.0.0.1:{port}", TOKEN)
    obs = np.zeros((8, 13), np.float32)
    answers = [client.act("attacker", obs)[0] for _ in range(20)]
    assert all(np.array_equal(a, answers[0]) for a in answers)
    client.close()
