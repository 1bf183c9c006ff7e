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
    tuned = TUNED_ON_POLICY["soccer"]
    assert cfg.env_config == tuned["env_config"]
    assert cfg.env_config["striker_ball_progress"] > 0 and cfg.env_config["shaping_gamma"] == 1
    assert cfg.policy_mapping == "kind"
    assert (cfg.ppo.epochs, cfg.ppo.minibatch_size) == (3, 2048)
    # from random weights: no warm start, no scripted games
    assert cfg.imitation.episodes == 0 and cfg.league.scripted_ratio == 0.0
    assert cfg.scripted_opponents == 0.0
    assert cfg.eval_every == TUNED["soccer"]["eval_every"]


def test_the_user_wins_key_by_key(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("ppo: {epochs: 2}\neval_every: 7\nenv_config: {striker_ball_approach: 0.3}\n")
    cfg, applied = _load("--env", "soccer", "--config", str(path))
    assert cfg.ppo.epochs == 2 and cfg.eval_every == 7
    # the tuned keys beside them stay, and only those are reported as applied
    assert cfg.ppo.minibatch_size == TUNED_ON_POLICY["soccer"]["ppo"]["minibatch_size"]
    assert applied["ppo"] == {"minibatch_size": cfg.ppo.minibatch_size}
    assert cfg.env_config["striker_ball_approach"] == 0.3
    assert cfg.env_config["striker_ball_progress"] == 0.1
    assert "striker_ball_approach" not in applied["env_config"]
    assert "eval_every" not in applied
    assert applied["eval_every_episodes"] == TUNED["soccer"]["eval_every_episodes"]
    # the warm start is the user's to ask for
    path.write_text("imitation: {episodes: 100}\nleague: {scripted_ratio: 0.3}\n")
    cfg, _ = _load("--env", "soccer", "--config", str(path))
    assert cfg.imitation.episodes == 100 and cfg.league.scripted_ratio == 0.3


def test_off_with_the_flag_or_the_key_and_for_other_envs(tmp_path):
    cfg, applied = _load("--env", "soccer", "--no-tuned")
    assert applied == {}
    assert cfg.to_dict() == TrainConfig.from_dict({"env": "soccer", "scenes": cfg.scenes}).to_dict()
    path = tmp_path / "c.yaml"
    path.write_text("tuned: false\n")
    cfg, applied = _load("--env", "soccer", "--config", str(path))
    assert applied == {} and cfg.env_config == {} and cfg.policy_mapping == "auto"
    cfg, applied = _load()  # usv: none
    assert applied == {}


def test_what_an_algorithm_cannot_use_is_left_out():
    cfg, applied = _load("--env", "soccer", "--algo", "maddpg")
    assert "league" not in applied and "ppo" not in applied
    assert cfg.env_config == {} and cfg.policy_mapping == "auto"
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
    assert applied == {} and cfg.env_config == {}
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
