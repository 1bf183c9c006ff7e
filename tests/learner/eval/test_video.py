"""Episode videos: the HUD drawn into the frames, the MP4 and GIF files, the flags of
``mpo plot video``, and the evaluation videos a run sends to TensorBoard."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

import envs
from learner.app.cli.main import main
from learner.eval.hud import HudLine, draw_hud, hud_text
from learner.eval.matchup import Side
from learner.eval.recording import HOLD_SECONDS, record_episode
from learner.eval.video import gif_bytes, video_format, write_mp4, write_video

SCRIPTED = Side("scripted")
USV_SIDES = {"attacker": SCRIPTED, "defender": SCRIPTED}


def _frames(n: int = 12, size: tuple[int, int] = (96, 64)) -> list[np.ndarray]:
    """``n`` frames (width x height ``size``) of a square moving left to right."""
    w, h = size
    out = []
    for i in range(n):
        f = np.full((h, w, 3), 30, np.uint8)
        x = 4 + i * (w - 24) // max(n - 1, 1)
        f[h // 3 : h // 3 + 16, x : x + 16] = (250, 200, 40)
        out.append(f)
    return out


# -- the HUD -------------------------------------------------------------------------------
def test_the_hud_changes_the_top_band_and_nothing_below_it():
    frame = np.full((240, 320, 3), 100, np.uint8)
    lines = [HudLine("step 12/1000"), HudLine("attacker throttle 80%", (255, 110, 100))]
    out = draw_hud(frame, lines)
    assert out.shape == frame.shape and out.dtype == np.uint8
    assert (frame == 100).all()  # a copy: the frame itself is untouched
    changed = np.any(out != frame, axis=2)
    rows = np.flatnonzero(changed.any(axis=1))
    assert changed.sum() > 500  # text and the band behind it
    assert rows.max() < 240 // 3  # the band is at the top
    assert (out[0, 0] < 100).all() and (out == 45).all(axis=2).sum() > 1000  # a dark band
    assert (out[rows.max() + 1 :] == 100).all()
    # white text on the band: some pixels brighter than the frame
    assert (out.max(axis=2) > 200).sum() > 50
    # the attacker's line in its colour: reddish pixels
    r, g, b = (out[..., i].astype(int) for i in range(3))
    assert ((r - b > 60) & (r > 150)).sum() > 10


def test_the_banner_is_drawn_across_the_bottom():
    frame = np.full((200, 200, 3), 100, np.uint8)
    out = draw_hud(frame, [], banner="reached target: attacker wins")
    changed = np.flatnonzero(np.any(out != frame, axis=2).any(axis=1))
    assert changed.min() > 200 // 2 and changed.max() == 199
    assert np.array_equal(draw_hud(frame, [], ""), frame)  # nothing to draw: the same pixels
    with pytest.raises(ValueError, match="uint8"):
        draw_hud(frame.astype(np.float32), [])


def test_different_hud_text_gives_different_pixels():
    frame = np.zeros((120, 160, 3), np.uint8)
    a = draw_hud(frame, [HudLine("step 1")])
    b = draw_hud(frame, [HudLine("step 2")])
    assert (a != b).any()


def test_usv_hud_names_the_step_the_actions_and_the_distances():
    env = envs.make("usv")
    try:
        env.reset(seed=3)
        hud = hud_text("usv", env, 0, {})
        assert hud.lines[0].text == "step 0/1000" and hud.banner == "" and not hud.above
        actions = {"attacker": np.array([1.0, -0.5]), "defender": np.array([-1.0, 1.0])}
        env.step(actions)
        text = [ln.text for ln in hud_text("usv", env, 1, actions).lines]
        assert text[0] == "step 1/1000"
        # throttle 100 % and rudder -0.5 x 40 = -20 deg; the defender 0.2 floor and +40 deg
        assert "throttle 100%" in text[1] and "rudder -20 deg" in text[1]
        assert "throttle  20%" in text[2] and "rudder +40 deg" in text[2]
        (ax, ay), (dx, dy) = env.positions()["attacker"], env.positions()["defender"]
        assert f"{np.hypot(ax - 50, ay - 50):5.1f} m" in text[3]
        assert f"apart {np.hypot(ax - dx, ay - dy):5.1f} m" in text[3]
        ending = {
            "attacker": {"outcome": "out_of_bounds", "success": False},
            "defender": {"outcome": "out_of_bounds", "success": True},
        }
        assert hud_text("usv", env, 2, actions, ending).banner == "out of bounds: defender wins"
    finally:
        env.close()


def test_soccer_hud_names_the_score_and_the_actions_above_the_pitch():
    env = envs.make("soccer")
    try:
        env.reset(seed=0)
        actions = {"blue_goalie": 1, "blue_striker": 3, "red_goalie": 0, "red_striker": 6}
        hud = hud_text("soccer", env, 7, actions)
        text = [ln.text.split() for ln in hud.lines]
        assert text[0] == ["step", "7/1000", "blue", "0", "-", "0", "red"]
        assert text[1] == ["blue", "goalie", "forward", "striker", "turn", "left"]
        assert text[2] == ["red", "goalie", "noop", "striker", "right"]
        assert hud.banner == "" and hud.above
        ending = {a: {"outcome": "conceded", "success": False} for a in actions}
        ending["red_striker"] = {"outcome": "scored", "success": True}
        hud = hud_text("soccer", env, 8, actions, ending)
        assert hud.lines[0].text.endswith("blue 0 - 1 red")
        assert hud.banner.startswith("goal for red")
    finally:
        env.close()


def test_a_hud_above_the_frame_adds_a_strip_and_hides_nothing():
    frame = np.random.default_rng(0).integers(0, 255, (90, 160, 3), dtype=np.uint8)
    out = draw_hud(frame, [HudLine("step 3"), HudLine("blue goalie noop")], above=True)
    strip = out.shape[0] - frame.shape[0]
    assert strip > 0 and strip % 2 == 0 and out.shape[1:] == frame.shape[1:]
    assert np.array_equal(out[strip:], frame)  # the frame itself, whole, below the strip
    assert (out[:strip].max(axis=2) > 200).sum() > 20  # white text on the strip


# -- the files -----------------------------------------------------------------------------
def test_mp4_decodes_back_to_the_same_frames_size_and_count(tmp_path):
    import imageio.v2 as imageio

    frames = _frames(12, (96, 64))
    path = write_mp4(frames, tmp_path / "a.mp4", fps=8)
    reader = imageio.get_reader(path, format="FFMPEG")
    try:
        meta = reader.get_meta_data()
        decoded = [np.asarray(f) for f in reader]
    finally:
        reader.close()
    assert meta["codec"] == "h264" and meta["fps"] == 8
    assert meta["size"] == (96, 64)
    assert len(decoded) == 12
    assert decoded[0].shape == (64, 96, 3)
    # lossy, but close: the moving square is where it was drawn
    err = np.abs(decoded[6].astype(int) - frames[6].astype(int)).mean()
    assert err < 8
    assert path.read_bytes()[4:8] == b"ftyp"  # an MP4 container


def test_mp4_is_yuv420p_for_browsers(tmp_path):
    import subprocess

    import imageio_ffmpeg

    path = write_mp4(_frames(4, (64, 64)), tmp_path / "b.mp4", fps=4)
    probe = subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)],
        capture_output=True,
        text=True,
    )
    assert "h264" in probe.stderr and "yuv420p" in probe.stderr


def test_mp4_pads_an_odd_frame_size(tmp_path):
    import imageio.v2 as imageio

    path = write_mp4(_frames(3, (65, 47)), tmp_path / "odd.mp4", fps=5)
    with imageio.get_reader(path, format="FFMPEG") as reader:
        assert reader.get_meta_data()["size"] == (66, 48)
        assert reader.count_frames() == 3


def test_gif_keeps_every_frame(tmp_path):
    from PIL import Image

    frames = _frames(5, (40, 30))
    path = write_video(frames, tmp_path / "a.gif", fps=5)
    with Image.open(path) as im:
        assert im.n_frames == 5 and im.size == (40, 30)
        assert im.info["duration"] == 200
    assert gif_bytes(frames, 5)[:6] == b"GIF89a"
    with pytest.raises(ValueError, match="no frames"):
        gif_bytes([], 5)
    with pytest.raises(ValueError, match="different sizes"):
        gif_bytes([frames[0], frames[0][:10]], 5)


def test_video_format_by_extension_or_flag():
    assert video_format("a.mp4") == "mp4"
    assert video_format("a.GIF") == "gif"
    assert video_format("a", "gif") == "gif"
    assert video_format("a.mp4", "mp4") == "mp4"
    with pytest.raises(ValueError, match="cannot hold gif"):
        video_format("a.mp4", "gif")
    with pytest.raises(ValueError, match="extension .avi"):
        video_format("a.avi")
    with pytest.raises(ValueError, match="unknown video format"):
        video_format("a.mp4", "webm")


# -- recording and the command -------------------------------------------------------------
def test_record_episode_keeps_every_nth_frame_with_its_hud():
    rec = record_episode("usv", {}, USV_SIDES, seed=0, every=10, size=(160, 128))
    held = round(HOLD_SECONDS * rec.fps)
    # the reset's frame, every 10th step, the last step (if not a multiple), the hold
    kept = rec.steps // 10 + 1 + (rec.steps % 10 != 0)
    assert len(rec.frames) == kept + held
    assert rec.frames[0].shape == (128, 160, 3)
    assert rec.fps == 1  # usv decides at 10 Hz: every 10th frame is real time at 1 fps
    assert rec.outcome["attacker"] == rec.outcome["defender"] != ""
    bare = record_episode("usv", {}, USV_SIDES, seed=0, every=10, size=(160, 128), hud=False)
    assert len(bare.frames) == len(rec.frames)
    assert (bare.frames[0] != rec.frames[0]).any()  # the HUD is in the frame
    assert np.array_equal(bare.frames[0][-20:], rec.frames[0][-20:])  # and only at the top
    assert (bare.frames[-1][-20:] != rec.frames[-1][-20:]).any()  # the outcome banner


def test_plot_video_writes_an_mp4_by_its_extension(tmp_path, capsys):
    import imageio.v2 as imageio

    out = tmp_path / "e.mp4"
    argv = ["plot", "video", "all=scripted", "--env", "usv", "--every", "10"]
    assert main([*argv, "--size", "160x160", "--out", str(out)]) == 0
    assert "written" in capsys.readouterr().out
    with imageio.get_reader(out, format="FFMPEG") as reader:
        assert reader.get_meta_data()["size"] == (160, 160)
        assert reader.count_frames() > 3
    assert main([*argv, "--size", "96x96", "--format", "gif", "--out", str(tmp_path / "e")]) == 0
    assert (tmp_path / "e.gif").read_bytes()[:3] == b"GIF"


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--out", "x.mp4", "--format", "gif"], "cannot hold gif"),
        (["--out", "x.avi"], "extension .avi"),
    ],
)
def test_plot_video_refuses_a_bad_format_before_it_plays(tmp_path, capsys, flags, message):
    flags = [str(tmp_path / f) if f.startswith("x.") else f for f in flags]
    assert main(["plot", "video", "all=scripted", "--env", "usv", *flags]) == 2
    err = capsys.readouterr().err
    assert "mpo plot: error: --out:" in err and message in err
    assert not list(tmp_path.iterdir())  # nothing written


def test_plot_video_format_flag_accepts_only_mp4_and_gif(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["plot", "video", "all=scripted", "--format", "webm"])
    assert exc.value.code == 2
    assert "invalid choice: 'webm'" in capsys.readouterr().err
