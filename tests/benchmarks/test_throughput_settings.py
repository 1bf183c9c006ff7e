"""``benchmarks/throughput.py --set KEY=VALUE``: settings under every measurement, read as
YAML into a nested dict, and a bad one refused at the door with the setting named; ``--tuned``:
the env's tuned training settings under them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from tests.support.scripts import load_script

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "benchmarks" / "throughput.py"


def _throughput():
    return load_script(SCRIPT, "throughput_under_test")


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=120
    )


def test_a_setting_is_a_nested_dict_with_its_yaml_value():
    parse = _throughput().parse_setting
    assert parse("ppo.epochs=3") == {"ppo": {"epochs": 3}}
    assert parse("policy_mapping=kind") == {"policy_mapping": "kind"}
    assert parse("selector.enabled=false") == {"selector": {"enabled": False}}
    assert parse("ppo.lr=1e-4") == {"ppo": {"lr": 1e-4}}


def test_the_settings_reach_the_measured_config():
    tp = _throughput()
    tp.SETTINGS = tp.merge(tp.parse_setting("ppo.epochs=3"), tp.parse_setting("scenes=3"))
    cfg = tp.usv_cfg(seed=5)
    assert (cfg.ppo.epochs, cfg.scenes, cfg.seed, cfg.eval_episodes) == (3, 3, 5, 0)


def test_a_bad_setting_is_refused_naming_it():
    unknown = _run("--set", "ppo.epoch=3", "--only", "tight")
    assert unknown.returncode == 2
    assert "--set: ppo.epoch: unknown setting" in unknown.stderr
    shapeless = _run("--set", "ppo", "--only", "tight")
    assert shapeless.returncode == 2
    assert "expected KEY=VALUE" in shapeless.stderr


def test_tuned_starts_from_what_mpo_train_env_soccer_trains_with():
    tp = _throughput()
    settings = tp.training_settings("soccer")
    tp.SETTINGS = tp.merge(settings, tp.parse_setting("ppo.epochs=2"), env_config_by_key=True)
    cfg = tp.usv_cfg()
    assert cfg.policy_mapping == "kind" and cfg.ppo.minibatch_size == 2048
    assert cfg.ppo.epochs == 2  # --set goes over the tuned value
    assert cfg.env_config["striker_ball_progress"] > 0
    # a throughput window trains only: no periodic evaluation, no warm start
    assert "eval_every" not in settings and "imitation" not in settings
    assert tp.training_settings("usv") == {}
