"""``mpo export`` on a tiny USV run: the files, the metadata (in the ONNX model and in
the JSON beside it) and the token; ``mpo serve``'s refusals of bad arguments."""

from __future__ import annotations

import json
import stat

import numpy as np
import pytest

from learner.app.cli.main import main
from learner.app.serial import SerialTrainer
from learner.contract.config import TrainConfig
from learner.eval.matchup import load_side
from learner.serve.export import read_metadata
from learner.serve.parity import compare, recorded_observations
from learner.serve.policies import PolicySet, read_bundle


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    path = tmp_path_factory.mktemp("run")
    cfg = TrainConfig.from_dict(
        {"env": "usv", "scenes": 1, "steps": 2000, "steps_per_round": 1000, "eval_episodes": 0}
    ).with_algo_defaults()
    SerialTrainer(cfg, path, progress=False).train()
    return path


def test_export_writes_one_model_per_policy_with_its_metadata(run, tmp_path, capsys):
    out = tmp_path / "export"
    assert main(["export", str(run), "--out", str(out)]) == 0
    assert "exported 2 policies of usv (v2)" in capsys.readouterr().out
    index = json.loads((out / "export.json").read_text())
    assert set(index["policies"]) == {"attacker", "defender"}
    assert index["env"] == "usv" and index["weights_version"] == 2
    for pid in ("attacker", "defender"):
        meta = json.loads((out / f"{pid}.json").read_text())
        assert read_metadata(out / f"{pid}.onnx") == meta
        assert meta["kind"] == pid and meta["head"] == "gaussian"
        assert meta["env"] == "usv" and meta["env_version"] == 1
        assert meta["weights_version"] == 2 and meta["obs_normalization"] == "none"
        assert meta["obs_space"]["shape"] == [13]
        assert meta["action_space"] == {
            "type": "Box",
            "shape": [2],
            "dtype": "float32",
            "low": [-1.0, -1.0],
            "high": [1.0, 1.0],
        }
        assert meta["outputs"]["dist"] == "mean[act_dim], log_std[act_dim]"
    token = out / "token"
    assert token.read_text() == (run / "token").read_text()
    assert stat.S_IMODE(token.stat().st_mode) == 0o600


def test_exported_run_acts_as_its_numpy_actors(run, tmp_path):
    out = tmp_path / "export"
    assert main(["export", str(run / "checkpoints" / "latest.pt"), "--out", str(out)]) == 0
    policies = PolicySet(read_bundle(out))
    side = load_side(str(run))
    for pid, weights in side.weights.items():
        obs = recorded_observations("usv", pid, n=300)
        result = compare(policies, pid, weights, obs)
        assert result["action_max_abs"] <= 1e-5 and result["mismatches"] == 0
        assert np.isfinite(result["raw_max_abs"])


@pytest.mark.parametrize(
    "argv, message",
    [
        (["export", "no-such-run", "--out", "x"], "no such run directory"),
        (["serve", "{tmp}"], "neither an export folder nor a run directory"),
        (["serve", "{run}", "--autoscale", "3:1", "--token-file", "{tmp}/none"], "token"),
        (["serve", "{run}", "--tls-cert", "{tmp}/cert.pem"], "needs both --tls-cert and"),
        (
            ["serve", "{run}", "--tls-self-signed", "--tls-cert", "c", "--tls-key", "k"],
            "--tls-self-signed: not with",
        ),
        (
            ["serve", "{run}", "--tls-cert", "{tmp}/none.pem", "--tls-key", "{tmp}/none.key"],
            "TLS: cannot read",
        ),
        (["serve", "{run}", "--tls-cert", "{run}/token", "--tls-key", "{run}/token"], "no PEM"),
    ],
)
def test_bad_arguments_end_with_one_line(run, tmp_path, capsys, argv, message):
    argv = [a.format(tmp=tmp_path, run=run) for a in argv]
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_serve_config_builder_reads_the_export_and_the_token(run, tmp_path, monkeypatch):
    from learner.serve.app import build

    out = tmp_path / "export"
    assert main(["export", str(run), "--out", str(out)]) == 0
    monkeypatch.setenv("MPO_SERVE_TOKEN", "from-env")
    args = {"export_dir": str(out), "port": 0, "autoscaling_config": {"max_replicas": 3}}
    app = build(args)
    front = app._bound_deployment
    policies, metadata, token, host, port, _, tls = front.init_args
    assert tls is None
    assert token == "from-env" and host == "0.0.0.0" and port == 0
    assert set(metadata) == {"attacker", "defender"}
    config = policies._bound_deployment._deployment_config
    assert config.autoscaling_config.max_replicas == 3
    with_file = build({**args, "token_file": str(out / "token")})
    assert with_file._bound_deployment.init_args[2] == (run / "token").read_text()
    from learner.serve.tls import write_self_signed

    pair, cert = write_self_signed(tmp_path, "127.0.0.1")
    key = tmp_path / "tls" / "key.pem"
    with_tls = build({**args, "tls_cert_file": str(cert), "tls_key_file": str(key)})
    assert with_tls._bound_deployment.init_args[6] == pair
    with pytest.raises(ValueError, match="needs both"):
        build({**args, "tls_cert_file": str(cert)})
