"""The learner's update over 2 ranks (``learner/service/ranks.py``: the test process as
rank 0, one Ray actor as rank 1, gloo on 127.0.0.1) against one process: two rounds of the
same episodes end with the parameters of the plain loop on the whole batch, the helper's
equal to rank 0's; and a short distributed run with ``--learner-ranks 2`` trains."""

import copy

import pytest
import ray
import torch

import envs
from learner.algo.diagnostics import RATIO_KEYS
from learner.algo.factory import make_algorithm
from learner.contract.config import ConfigError, TrainConfig
from learner.contract.problem import build_problem
from learner.contract.runner import SceneRunner, collect
from learner.service.ranks import RankGroup, cut, shard_rows
from tests.support.helpers import toy_cfg

ATOL = 1e-5  # two updates of 2 policies; the data-parallel sums add in another order


def test_shards_cover_the_batch_in_order():
    assert shard_rows(10, 3) == [(0, 3), (3, 6), (6, 10)]
    assert shard_rows(1, 2) == [(0, 0), (0, 1)]
    batch = {c: torch.arange(7.0) for c in ("obs", "critic_obs", "actions", "logp")}
    batch |= {c: torch.arange(7.0) for c in ("advantages", "returns", "values")}
    shards = cut({"p": batch}, 2)
    assert torch.equal(torch.cat([s["p"]["obs"] for s in shards]), batch["obs"])


def test_ranks_are_refused_where_they_cannot_work():
    with pytest.raises(ConfigError, match="learner_ranks"):
        TrainConfig.from_dict({"algo": "maddpg", "runtime": {"learner_ranks": 2}})
    with pytest.raises(ConfigError, match="learner_ranks"):
        TrainConfig.from_dict({"runtime": {"learner_ranks": 0}})


def _episodes(cfg, problem, algo, steps: int):
    runners = [SceneRunner(envs.make(cfg.env), problem.mapping, i, 7) for i in range(2)]
    for runner in runners:
        runner.set_weights(algo.actor_weights(), algo.version)
    return collect(runners, steps)


@pytest.mark.ray
@pytest.mark.slow
def test_two_ranks_train_as_one_process(ray_session):
    cfg = TrainConfig.from_dict(
        {
            "env": "usv",
            "ppo": {"hidden": 32, "epochs": 2, "minibatch_size": 128, "fast_update": False},
            "runtime": {"learner_ranks": 2},
        }
    )
    problem = build_problem(cfg)
    one = make_algorithm(cfg, problem.specs, problem.mapping)
    two = copy.deepcopy(one)
    group = RankGroup(cfg, two, "cpu", {"num_cpus": 0})
    two.trainer = group
    try:
        for round_ in range(2):
            episodes = _episodes(cfg, problem, one, 700)
            want = one.update(episodes, 0.1 * round_)
            got = two.update(episodes, 0.1 * round_)
            # the data-parallel update does not gather the over-the-epochs ratio diagnostics
            # of own and borrowed steps (RATIO_KEYS); every other statistic it gives alike
            missing = set(want) - set(got)
            assert {key.rsplit("/", 1)[-1] for key in missing} <= RATIO_KEYS, missing
            for key in set(want) & set(got):
                assert got[key] == pytest.approx(want[key], abs=1e-4, nan_ok=True), key
        assert one.rng.bit_generator.state == two.rng.bit_generator.state
        helper = ray.get(group.helpers[0].parameters.remote())
        moved = 0.0
        for pid in one.actors:
            mine = [*two.actors[pid].parameters(), *two.critics[pid].parameters()]
            plain = [*one.actors[pid].parameters(), *one.critics[pid].parameters()]
            for a, b, h in zip(mine, plain, helper[pid], strict=True):
                torch.testing.assert_close(a.detach(), b.detach(), atol=ATOL, rtol=0)
                torch.testing.assert_close(a.detach(), h, atol=0, rtol=0)  # the ranks agree
            start = make_algorithm(cfg, problem.specs, problem.mapping).actors[pid]
            for p, q in zip(start.parameters(), one.actors[pid].parameters(), strict=True):
                moved += float((p - q).detach().abs().max())
        assert moved > 1e-3  # the updates changed something
    finally:
        group.close()


@pytest.mark.ray
@pytest.mark.slow
def test_a_distributed_run_trains_over_two_ranks(ray_session, tmp_path):
    from learner.app.distributed import launch

    cfg = toy_cfg(steps=1_200, steps_per_round=300, runtime={"learner_ranks": 2})
    summary = launch(cfg, tmp_path / "run", progress=False)
    assert summary["updates"] >= 3
    assert summary["env_steps"] >= 1_200
