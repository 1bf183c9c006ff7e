"""Bad config gets one clear error line naming the field, before anything runs."""

import json

import pytest

from learner.app.cli.main import main
from learner.contract.config import TrainConfig


@pytest.mark.parametrize(
    "argv, field",
    [
        (["--algo", "sac"], "--algo"),
        (["--env", "chess"], "env"),
        (["--scenes", "-2"], "--scenes"),
        (["--steps", "0"], "--steps"),
        (["--scenes", "two"], "--scenes"),
        (["--scene", "3"], "--scene"),  # no prefix matching: a misspelt flag is an error
    ],
)
def test_bad_flags(argv, field, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        code = main(["train", "--serial", "--out", str(tmp_path / "r"), *argv])
        raise SystemExit(code)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert field in err[-1]
    assert not (tmp_path / "r").exists()  # nothing ran, nothing written


@pytest.mark.parametrize(
    "yaml_text, field",
    [
        ("ppo: {ratio_mode: quotient}", "ppo.ratio_mode"),
        ("ppo: {hidden: 0}", "ppo.hidden"),
        ("ppo: {minibatch_size: -5}", "ppo.minibatch_size"),
        ("selector: {own: some}", "selector.own"),
        ("scenes: -1", "scenes"),
        ("steps_per_round: 1.5", "steps_per_round"),
        ("learning_rate: 0.1", "learning_rate"),
        ("ppo: [1, 2]", "ppo"),
        ("- just a list", "--config"),
        ("ppo: {gamma: 1.5}", "ppo.gamma"),
        ("runtime: {autoscale_min: 3, autoscale_max: 1}", "runtime.autoscale_min"),
        ("runtime: {max_calls: 4}", "runtime.max_calls"),
        ("runtime: {learner_threads: 0}", "runtime.learner_threads"),
    ],
)
def test_bad_config_file(yaml_text, field, tmp_path, capsys):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml_text)
    code = main(["train", "--serial", "--config", str(cfg), "--out", str(tmp_path / "r")])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("mpo train: error: ")
    assert field in err[0]
    assert not (tmp_path / "r").exists()


def test_missing_config_file(tmp_path, capsys):
    assert main(["train", "--serial", "--config", str(tmp_path / "nope.yaml")]) == 2
    assert "--config" in capsys.readouterr().err


def test_serial_run_writes_the_run_directory(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("steps_per_round: 400\nppo: {hidden: 16, minibatch_size: 64}\n")
    out = tmp_path / "run"
    code = main(
        [
            "train",
            "--serial",
            "--env",
            "tests.support.toy_env:WalkEnv",
            "--steps",
            "800",
            "--scenes",
            "2",
            "--out",
            str(out),
            "--config",
            str(cfg),
            "--no-progress",
        ]
    )
    assert code == 0
    for name in (
        "config.yaml",
        "metrics.jsonl",
        "summary.json",
        "learning_curve.png",
        "checkpoints/latest.pt",
    ):
        assert (out / name).exists(), name
    shown = capsys.readouterr().out
    assert "run directory" in shown
    counts = json.loads((out / "summary.json").read_text())["counts"]
    n = json.loads((out / "summary.json").read_text())["episodes"]
    assert counts["episodes_received"] == counts["episodes_trained"] == n > 0
    assert counts["episodes_lost"] == counts["episodes_stale"] == 0
    assert f"episodes: received {n}  trained {n}  stale 0" in shown
    # a second train into the same directory is refused rather than overwriting it
    assert main(["train", "--serial", "--out", str(out), "--steps", "10"]) == 2


def test_address_reaches_the_launcher(tmp_path, monkeypatch):
    import learner.app.distributed

    seen = {}

    def fake_launch(cfg, out, **kwargs):
        seen.update(kwargs, scenes=cfg.scenes)
        return {"env_steps": 0, "updates": 0, "wall_seconds": 0.0, "eval_episodes": 0}

    monkeypatch.setattr(learner.app.distributed, "launch", fake_launch)
    code = main(["train", "--address", "auto", "--scenes", "3", "--out", str(tmp_path / "r")])
    assert code == 0
    assert seen["address"] == "auto" and seen["scenes"] == 3 and seen["resume"] is False


@pytest.mark.parametrize(
    "argv, field",
    [
        (["--autoscale", "8:1"], "--autoscale"),
        (["--autoscale", "0:4"], "--autoscale"),
        (["--autoscale", "4"], "--autoscale"),
        (["--autoscale", "one:two"], "--autoscale"),
        (["--autoscale", "1:"], "--autoscale"),
        (["--autoscale", "1:4", "--serial"], "--autoscale"),
        (["--autoscale", "2:4", "--scenes", "8"], "--scenes"),
    ],
)
def test_bad_autoscale(argv, field, tmp_path, capsys):
    code = main(["train", "--out", str(tmp_path / "r"), *argv])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mpo train: error: ")
    assert field in err[0]
    assert not (tmp_path / "r").exists()


def test_autoscale_reaches_the_config(tmp_path, monkeypatch):
    import learner.app.distributed

    seen = {}

    def fake_launch(cfg, out, **kwargs):
        rt = cfg.runtime
        seen.update(scenes=cfg.scenes, lo=rt.autoscale_min, hi=rt.autoscale_max)
        return {"env_steps": 0, "updates": 0, "wall_seconds": 0.0, "eval_episodes": 0}

    monkeypatch.setattr(learner.app.distributed, "launch", fake_launch)
    assert main(["train", "--autoscale", "2:6", "--out", str(tmp_path / "r")]) == 0
    assert seen == {"scenes": 2, "lo": 2, "hi": 6}  # it starts at MIN
    assert main(["train", "--autoscale", "2:6", "--scenes", "5", "--out", str(tmp_path / "s")]) == 0
    assert seen["scenes"] == 5


def test_status_json_gives_64_bit_integers_as_numbers():
    """``mpo status --json``: int64 fields, in maps and nested messages too, are JSON numbers
    (protobuf's own JSON mapping writes them as strings); text stays text."""
    from google.protobuf.json_format import MessageToDict

    from learner.app.cli.ops import _int64s_as_numbers
    from protos import mpo_pb2 as pb

    s = pb.Status(version=3, episodes_lost=2, episodes_training=7, run_dir="runs/7")
    s.workers.add(worker_id="scene-0", episodes=11)
    s.placement["learner"].pid = 1234
    s.placement["learner"].node_id = "1234"
    s.rejected_by_reason["bad_shape"] = 5
    raw = MessageToDict(s, preserving_proto_field_name=True)
    assert raw["version"] == "3"  # what protobuf alone gives
    data = json.loads(json.dumps(_int64s_as_numbers(s, raw)))
    assert (data["version"], data["episodes_lost"], data["episodes_training"]) == (3, 2, 7)
    assert data["workers"][0] == {"worker_id": "scene-0", "episodes": 11}
    assert data["placement"]["learner"] == {"pid": 1234, "node_id": "1234"}
    assert data["rejected_by_reason"] == {"bad_shape": 5} and data["run_dir"] == "runs/7"


def test_train_says_which_parts_of_mpo_would_never_act():
    from learner.app.cli.train import what_stays_off
    from learner.contract.tuned import with_tuned

    def notes(**data):
        return what_stays_off(TrainConfig.from_dict(with_tuned(data)[0]))

    shared = notes(env="soccer")  # soccer's tuned settings: one network per kind
    assert [n.split(":")[0] for n in shared] == ["league", "selector"]
    assert "policy_mapping: kind" in shared[0] and "no donor" in shared[1]
    assert notes(env="soccer", policy_mapping="team_kind") == []
    usv = notes(env="usv")  # the league waits, and its snapshots are the only donors
    assert "5,000,000 env steps" in usv[0] and "snapshots alone" in usv[1]
    assert notes(env="usv", league={"start_env_steps": 0})[0].startswith("selector:")
    assert notes(env="usv", algo="ippo") == [notes(env="usv")[0]]
    assert notes(env="usv", algo="maddpg") == []
