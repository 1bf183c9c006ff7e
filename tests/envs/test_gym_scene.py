"""The ``gym:`` adapter: gymnasium's MuJoCo envs run out of the box, and an env whose code
needs a package that is not installed is one line naming it, not a traceback."""

import gymnasium as gym
import numpy as np
import pytest

import envs
from learner.app.cli.main import main

MISSING = "MpoTestNeedsMissing-v0"


@pytest.fixture
def needs_missing():
    gym.register(MISSING, entry_point="tests.support.needs_missing:Env")
    yield f"gym:{MISSING}"
    gym.registry.pop(MISSING, None)


def test_gymnasium_mujoco_env_runs_out_of_the_box():
    env = envs.make("gym:InvertedPendulum-v5")  # gymnasium[mujoco]: mujoco and imageio
    try:
        obs, _ = env.reset(seed=0)
        assert obs["agent"].shape == (4,) and obs["agent"].dtype == np.float32
        _, reward, _, _, _ = env.step({"agent": np.zeros(1, np.float32)})
        assert reward["agent"] == 1.0
    finally:
        env.close()


def test_missing_package_is_one_line_naming_it(needs_missing):
    with pytest.raises(ValueError, match="needs the Python package 'mpo_test_package_not_"):
        envs.validate_name(needs_missing)
    with pytest.raises(ValueError, match="pip install mpo_test_package_not_installed"):
        envs.make(needs_missing)


def test_mpo_train_says_which_package_is_missing(needs_missing, tmp_path, capsys):
    code = main(["train", "--serial", "--env", needs_missing, "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith(f"mpo train: error: env: gymnasium env '{MISSING}' needs")
    assert "'mpo_test_package_not_installed'" in err[0]
    assert not (tmp_path / "r").exists()  # nothing ran, nothing written


def test_unknown_gymnasium_id_is_one_line(tmp_path, capsys):
    code = main(["train", "--serial", "--env", "gym:Nope-v0", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "cannot make gymnasium env 'Nope-v0'" in err[0]
