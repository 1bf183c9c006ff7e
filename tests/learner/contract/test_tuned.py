"""The env's tuned settings under the user's (learner/contract/tuned.py, ``mpo train``)."""

import argparse

import pytest

import learner.app.cli.train as train_cli
from learner.contract.config import TrainConfig
from learner.contract.tuned import TUNED, TUNED_ON_POLICY, tuned_defaults, with_tuned


def _load(*argv):
    parser = argparse.ArgumentParser()
    train_cli.add_parser(parser.add_subparsers())
    args = parser.parse_args(["train", *argv])
    return train_cli.load_config(args), args.tuned_applied


def test_soccer_starts_from_its_tuned_settings():
    cfg, applied = _load("--env", "soccer")
    assert applied == tuned_defaults("soccer", "mpo")
    assert cfg.env_config == {}
    assert cfg.imitation.episodes == TUNED_ON_POLICY["soccer"]["imitation"]["episodes"] > 0
    assert cfg.league.scripted_ratio == TUNED_ON_POLICY["soccer"]["league"]["scripted_ratio"]
    assert cfg.eval_every == TUNED["soccer"]["eval_every"]


def test_the_user_wins_key_by_key(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("imitation: {epochs: 2}\neval_every: 7\n")
    cfg, applied = _load("--env", "soccer", "--config", str(path))
    assert cfg.imitation.epochs == 2 and cfg.eval_every == 7
    # the tuned keys beside them stay, and only those are reported as applied
    assert cfg.imitation.episodes == TUNED_ON_POLICY["soccer"]["imitation"]["episodes"]
    assert applied["imitation"] == {"episodes": cfg.imitation.episodes}
    assert "eval_every" not in applied
    assert applied["eval_every_episodes"] == TUNED["soccer"]["eval_every_episodes"]


def test_off_with_the_flag_or_the_key_and_for_other_envs(tmp_path):
    cfg, applied = _load("--env", "soccer", "--no-tuned")
    assert applied == {}
    assert cfg.to_dict() == TrainConfig.from_dict({"env": "soccer", "scenes": cfg.scenes}).to_dict()
    path = tmp_path / "c.yaml"
    path.write_text("tuned: false\n")
    cfg, applied = _load("--env", "soccer", "--config", str(path))
    assert applied == {} and cfg.imitation.episodes == 0
    cfg, applied = _load()  # usv: none
    assert applied == {}


def test_what_an_algorithm_cannot_use_is_left_out():
    cfg, applied = _load("--env", "soccer", "--algo", "maddpg")
    assert "imitation" not in applied and "league" not in applied
    assert cfg.imitation.episodes == 0
    assert applied == TUNED["soccer"]  # the evaluation settings stay
    # the user's own opponent pool or a league turned off: no tuned scripted share
    data, applied = with_tuned({"env": "soccer", "scripted_opponents": 0.2,
                                "league": {"enabled": False}})  # fmt: skip
    assert "league" not in applied
    TrainConfig.from_dict(data)  # valid
    data, applied = with_tuned({"env": "soccer", "league": {"enabled": False}})
    assert data["league"] == {"enabled": False}
    TrainConfig.from_dict(data)


def test_resume_takes_the_run_config_as_it_is(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("env: soccer\n")
    cfg, applied = _load("--resume", str(run))
    assert applied == {} and cfg.imitation.episodes == 0
    # the paper experiments resume with their config file, which says tuned: false
    extra = tmp_path / "c.yaml"
    extra.write_text("tuned: false\n")
    cfg, applied = _load("--resume", str(run), "--config", str(extra))
    assert applied == {} and cfg.env == "soccer"


@pytest.mark.parametrize("env", sorted(TUNED))
def test_tuned_settings_are_valid(env):
    for algo in ("mpo", "ippo", "maddpg"):
        data, _ = with_tuned({"env": env, "algo": algo})
        TrainConfig.from_dict(data)
