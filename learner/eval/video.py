"""Episode videos as files: MP4 (H.264, yuv420p, so that browsers play it, through the
ffmpeg that imageio-ffmpeg bundles) or animated GIF (Pillow); and a GIF's bytes, which is
what TensorBoard shows as a video. Frames are ``(H, W, 3)`` uint8 arrays
(``learner.eval.recording`` makes them)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

FORMATS = ("mp4", "gif")


def video_format(path: str | Path, fmt: str | None = None) -> str:
    """The format of the video file ``path``: ``fmt`` if given (it must agree with the
    file's extension, when it has one), else the extension's. ``ValueError`` says what is
    wrong."""
    suffix = Path(path).suffix.lower().lstrip(".")
    if fmt is not None:
        if fmt not in FORMATS:
            raise ValueError(f"unknown video format {fmt!r}; choose one of {', '.join(FORMATS)}")
        if suffix and suffix != fmt:
            raise ValueError(f"{path}: a .{suffix} file cannot hold {fmt}; name it .{fmt}")
        return fmt
    if suffix not in FORMATS:
        raise ValueError(
            f"{path}: cannot tell the video format from the extension "
            f"{('.' + suffix) if suffix else '(none)'}; use .mp4 or .gif (or --format)"
        )
    return suffix


def write_video(
    frames: list[np.ndarray], path: str | Path, fps: int = 10, fmt: str | None = None
) -> Path:
    """Write ``frames`` to ``path`` as ``fmt`` (default: by the extension)."""
    if video_format(path, fmt) == "mp4":
        return write_mp4(frames, path, fps)
    return write_gif(frames, path, fps)


def write_mp4(frames: list[np.ndarray], path: str | Path, fps: int = 10, crf: int = 26) -> Path:
    """H.264 in an MP4 container, pixel format yuv420p (what browsers decode), the index at
    the front (``+faststart``: it plays while it loads); ``crf`` is x264's quality, lower is
    better and bigger (23 is x264's default). Odd frame sizes are padded by one pixel
    (yuv420p needs even ones)."""
    import imageio.v2 as imageio

    path = Path(path)
    frames = _checked(frames, "write_mp4")
    h, w = frames[0].shape[:2]
    pad = ((0, h % 2), (0, w % 2), (0, 0))
    writer = imageio.get_writer(
        path,
        format="FFMPEG",
        mode="I",
        fps=fps,
        codec="libx264",
        pixelformat="yuv420p",
        macro_block_size=1,
        quality=None,
        ffmpeg_log_level="error",
        ffmpeg_params=["-crf", str(crf), "-preset", "slow", "-movflags", "+faststart"],
    )
    try:
        for frame in frames:
            writer.append_data(np.pad(frame, pad, mode="edge") if h % 2 or w % 2 else frame)
    finally:
        writer.close()
    return path


def write_gif(frames: list[np.ndarray], path: str | Path, fps: int = 10) -> Path:
    """Frames as an animated GIF that loops."""
    path = Path(path)
    path.write_bytes(gif_bytes(frames, fps))
    return path


def gif_bytes(frames: list[np.ndarray], fps: int = 10) -> bytes:
    """An animated GIF of ``frames`` (Pillow, which matplotlib brings), as bytes."""
    from PIL import Image

    frames = _checked(frames, "gif_bytes")
    images = [Image.fromarray(f) for f in frames]
    out = io.BytesIO()
    images[0].save(
        out,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=max(1, round(1000 / fps)),
        loop=0,
    )
    return out.getvalue()


def _checked(frames: list[np.ndarray], who: str) -> list[np.ndarray]:
    if not len(frames):
        raise ValueError(f"{who}: no frames")
    shape = frames[0].shape
    if len(shape) != 3 or shape[2] != 3:
        raise ValueError(f"{who}: frames must be (H, W, 3), got {shape}")
    for f in frames:
        if f.shape != shape:
            raise ValueError(f"{who}: frames of different sizes, {shape} and {f.shape}")
    return [np.ascontiguousarray(f, dtype=np.uint8) for f in frames]
