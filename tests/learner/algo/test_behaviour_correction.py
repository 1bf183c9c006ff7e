"""``ppo.behaviour_correction``: a policy's own steps acted by older weights enter the batch
as V-trace's (IMPALA), their surrogate's ratio against the learner at the update's start
times the truncated importance weight; on-policy steps are GAE's as without it."""

import numpy as np
import pytest
import torch

from learner.algo.ppo_loss import LEARNER_LOGP, WEIGHT
from learner.contract import columns as C
from learner.contract.config import ConfigError, TrainConfig
from tests.support.walks import walk_algo, walk_round


def _algo(correction: str):
    return walk_algo(ppo={"minibatch_size": 32, "behaviour_correction": correction})


def test_on_policy_steps_are_the_same_with_and_without_the_correction():
    plain, corrected = _algo("none"), _algo("vtrace")
    corrected.load_state_dict(plain.state_dict())
    _, pid, items = walk_round(plain)
    a, b = plain.batch(pid, items), corrected.batch(pid, items)
    assert a[WEIGHT].numpy() == pytest.approx(1.0)  # own steps (none borrowed here) weigh 1
    assert b[WEIGHT].numpy() == pytest.approx(1.0, abs=1e-4)  # rho = min(1, pi / mu) = 1
    for col in (C.ADVANTAGES, C.RETURNS, C.LOGP):
        assert b[col].numpy() == pytest.approx(a[col].numpy(), abs=1e-4)


def test_stale_own_steps_are_weighted_against_the_learner():
    algo = _algo("vtrace")
    episodes, pid, items = walk_round(algo)
    for _ in range(3):  # the learner moves on: the round's episodes are 3 updates stale
        algo.update(episodes, 0.0)
    batch = algo.batch(pid, items)
    learner = batch[LEARNER_LOGP]
    behaviour = torch.as_tensor(np.concatenate([s.trajectory.logp for s in items]))
    ratio = torch.exp(learner.sum(-1) - behaviour.sum(-1))
    assert float((ratio - 1).abs().max()) > 0.05  # they are off-policy now
    assert torch.equal(batch[C.LOGP], learner)  # PPO's ratio starts at 1, against the learner
    assert batch[WEIGHT].numpy() == pytest.approx(torch.clamp(ratio, max=1.0).numpy(), rel=1e-5)
    uncorrected = _algo("none")
    uncorrected.load_state_dict(algo.state_dict())
    assert torch.equal(uncorrected.batch(pid, items)[C.LOGP], behaviour)


def test_a_bad_correction_is_refused():
    with pytest.raises(ConfigError, match="ppo.behaviour_correction"):
        TrainConfig.from_dict({"ppo": {"behaviour_correction": "retrace"}})
