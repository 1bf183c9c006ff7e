"""Evaluation videos during training (``video_every``): TensorBoard gets, every
``video_every`` rounds, one episode per side as an animated GIF image summary."""

from __future__ import annotations

import io
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest
from PIL import Image

from learner.app.serial import SerialTrainer
from learner.contract.config import ConfigError, TrainConfig


def _videos(tb_dir) -> dict[str, list]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(tb_dir), size_guidance={"images": 0})
    acc.Reload()
    return {tag: acc.Images(tag) for tag in acc.Tags()["images"]}


def test_serial_run_sends_an_evaluation_video_per_side_every_video_every_rounds(tmp_path):
    cfg = TrainConfig.from_dict(
        {
            "env": "usv",
            "scenes": 1,
            "steps": 2000,
            "steps_per_round": 1000,
            "eval_episodes": 0,
            "eval_every": 0,
            "video_every": 2,
        }
    )
    SerialTrainer(cfg, tmp_path, progress=False).train()
    rows = [r for r in (tmp_path / "metrics.jsonl").read_text().splitlines() if r]
    assert len(rows) == 2  # 2 rounds: a video after round 2, none after round 1
    videos = _videos(tmp_path / "tb" / "videos")
    assert set(videos) == {"eval/attacker/video", "eval/defender/video"}
    for events in videos.values():
        assert len(events) == 1
        event = events[0]
        assert event.width == 240 and event.height == 240  # half the env's 480 x 480
        with Image.open(io.BytesIO(event.encoded_image_string)) as gif:
            assert gif.format == "GIF" and gif.size == (240, 240)
            assert gif.n_frames > 3
    # the metrics stay where they were: tb/ holds no images
    assert not _videos(tmp_path / "tb")


def test_video_every_is_off_by_default_and_not_negative():
    assert TrainConfig().video_every == 0
    with pytest.raises(ConfigError, match="video_every: must be >= 0"):
        TrainConfig.from_dict({"video_every": -1})


def test_train_flag_sets_video_every():
    from learner.app.cli.main import build_parser
    from learner.app.cli.train import load_config

    args = build_parser().parse_args(["train", "--serial", "--video-every", "5"])
    assert load_config(args).video_every == 5


@pytest.mark.ray
@pytest.mark.slow
def test_distributed_run_writes_the_videos_from_the_driver(ray_session, tmp_path):
    """The driver renders them (the learner actor writes tb/), every video_every versions."""
    from learner.app.distributed import launch

    cfg = TrainConfig.from_dict(
        {
            "env": "usv",
            "scenes": 1,
            "steps": 8000,
            "steps_per_round": 2000,
            "eval_episodes": 0,
            "eval_every": 0,
            "video_every": 1,
        }
    )
    summary = launch(cfg, tmp_path, progress=False)
    videos = _videos(tmp_path / "tb" / "videos")
    assert set(videos) == {"eval/attacker/video", "eval/defender/video"}
    steps = [e.step for e in videos["eval/attacker/video"]]
    assert 1 <= len(steps) <= summary["updates"]  # at most one per version
    assert steps == sorted(steps) and 0 < steps[0] <= summary["env_steps"]
    assert not _videos(tmp_path / "tb")
