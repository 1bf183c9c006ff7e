"""A run directory: what a training run leaves behind, the same for the serial
and the distributed mode.

    config.yaml        the full, validated config
    metrics.jsonl      one JSON line per update
    checkpoints/       latest.pt (+ ckpt-<version>.pt), written atomically
    tb/                TensorBoard event files (tb/videos: the evaluation videos)
    summary.json       evaluation against the scripted opponents, at the end
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from pathlib import Path
from typing import Any

import torch
import yaml

from learner.contract.players import parse_player

LATEST = "latest.pt"
_TEMP = re.compile(r"\..+\.[a-z0-9_]{8}")  # tempfile.mkstemp(prefix=f".{name}.")


class RunDir:
    def __init__(self, path: str | os.PathLike, tensorboard: bool = True):
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        self.ckpt_dir = self.path / "checkpoints"
        self.ckpt_dir.mkdir(exist_ok=True)
        self._tb = None
        self._tb_videos = None
        self._tensorboard = tensorboard

    # -- config ---------------------------------------------------------------
    def write_config(self, config: dict[str, Any]) -> None:
        atomic_write_bytes(
            self.path / "config.yaml", yaml.safe_dump(config, sort_keys=False).encode()
        )

    def read_config(self) -> dict[str, Any]:
        return yaml.safe_load((self.path / "config.yaml").read_text())

    # -- metrics --------------------------------------------------------------
    def log(self, row: dict[str, Any]) -> None:
        clean = {k: _jsonable(v) for k, v in row.items()}
        with open(self.path / "metrics.jsonl", "a") as f:
            f.write(json.dumps(clean) + "\n")
        if self._tensorboard:
            if self._tb is None:
                from torch.utils.tensorboard import SummaryWriter

                self._tb = SummaryWriter(str(self.path / "tb"))
            step = int(row.get("charts/env_steps", 0))
            for key, value in tensorboard_scalars(clean).items():
                self._tb.add_scalar(key, value, step)
            self._tb.flush()

    def log_video(self, tag: str, gif: bytes, size: tuple[int, int], step: int) -> None:
        """An animated GIF (``size`` = (width, height)) as a TensorBoard image summary, which
        the Images tab plays: what ``SummaryWriter.add_video`` writes, encoded by the caller
        (``add_video`` needs moviepy). Its own writer, the run ``tb/videos``, so that the
        driver of a distributed run can write it while the learner writes ``tb/``."""
        from tensorboard.compat.proto.summary_pb2 import Summary

        if self._tb_videos is None:
            from torch.utils.tensorboard import SummaryWriter

            self._tb_videos = SummaryWriter(str(self.path / "tb" / "videos"))
        image = Summary.Image(width=size[0], height=size[1], colorspace=3, encoded_image_string=gif)
        summary = Summary(value=[Summary.Value(tag=tag, image=image)])
        self._tb_videos.file_writer.add_summary(summary, int(step))
        self._tb_videos.flush()

    def metrics(self) -> list[dict[str, Any]]:
        """The rows logged so far. A last line without its newline is not a row yet: a
        learner is still writing it (a reader can see a write in progress page by page), or a
        kill cut it short (``truncate_metrics`` on resume then drops it)."""
        path = self.path / "metrics.jsonl"
        if not path.exists():
            return []
        whole = path.read_text().split("\n")[:-1]
        return [json.loads(line) for line in whole if line.strip()]

    def truncate_metrics(self, updates: int) -> None:
        """Keep only the lines up to ``updates`` (on resume: drop lines logged after
        the checkpoint we resume from, so the file has no duplicates)."""
        rows = [r for r in self.metrics() if r.get("updates", 0) <= updates]
        text = "".join(json.dumps(r) + "\n" for r in rows)
        atomic_write_bytes(self.path / "metrics.jsonl", text.encode())

    # -- checkpoints ----------------------------------------------------------
    def save_checkpoint(self, state: dict[str, Any], version: int, keep: int = 3) -> Path:
        """Write ``state`` as ``ckpt-<version>.pt`` and as the latest; the ``keep`` newest
        numbered ones stay."""
        path = self.ckpt_dir / f"ckpt-{version:06d}.pt"
        atomic_torch_save(state, path)
        atomic_torch_save(state, self.ckpt_dir / LATEST)
        old = sorted(self.ckpt_dir.glob("ckpt-*.pt"))[:-keep]
        for p in old:
            p.unlink(missing_ok=True)
        return path

    def latest_checkpoint(self) -> Path | None:
        path = self.ckpt_dir / LATEST
        return path if path.exists() else None

    def load_checkpoint(self, path: Path | None = None) -> dict[str, Any]:
        path = path or self.latest_checkpoint()
        if path is None:
            raise FileNotFoundError(f"no checkpoint in {self.ckpt_dir}")
        return torch.load(path, map_location="cpu", weights_only=False)

    def remove_partial_writes(self) -> list[Path]:
        """Delete the temp files of atomic writes that a kill cut short (``.<name>.<tmp>``
        beside the file they were to replace); the files themselves are whole. Only when
        no other process writes this run: the learner calls it on resume."""
        partial = [
            p
            for folder in (self.path, self.ckpt_dir)
            for p in folder.glob(".*")
            if p.is_file() and _TEMP.fullmatch(p.name)
        ]
        for p in partial:
            p.unlink(missing_ok=True)
        return partial

    def write_json(self, name: str, data: dict[str, Any]) -> None:
        atomic_write_bytes(self.path / name, json.dumps(data, indent=2).encode())

    def read_json(self, name: str) -> dict[str, Any] | None:
        path = self.path / name
        return json.loads(path.read_text()) if path.exists() else None

    def close(self) -> None:
        for writer in (self._tb, self._tb_videos):
            if writer is not None:
                writer.close()
        self._tb = self._tb_videos = None


def tensorboard_scalars(row: dict[str, Any]) -> dict[str, float]:
    """The numbers of a metrics row that TensorBoard gets: all of them but the Elo of each
    league snapshot (``league/<pid>@v<n>/elo``: a new tag for every snapshot taken, hundreds
    in a run), which ``metrics.jsonl`` keeps. In their place, per policy, the best and the
    mean Elo of its current pool (``league/<pid>/pool_elo_best``, ``.../pool_elo_mean``);
    the Elo of each policy's latest weights and of the scripted players stay as they are."""
    out: dict[str, float] = {}
    pools: dict[str, list[float]] = {}
    for key, value in row.items():
        if not isinstance(value, int | float):
            continue
        pid = _snapshot_of(key)
        if pid:
            pools.setdefault(pid, []).append(float(value))
        else:
            out[key] = value
    for pid, ratings in sorted(pools.items()):
        out[f"league/{pid}/pool_elo_best"] = max(ratings)
        out[f"league/{pid}/pool_elo_mean"] = sum(ratings) / len(ratings)
    return out


def _snapshot_of(key: str) -> str:
    """The policy whose snapshot's Elo ``key`` is (``league/attacker@v12/elo`` ->
    ``attacker``), or "" for any other key."""
    player = key.removeprefix("league/").removesuffix("/elo")
    if key != f"league/{player}/elo":
        return ""
    try:
        kind, pid, _ = parse_player(player)
    except ValueError:
        return ""
    return pid if kind == "snapshot" else ""


def atomic_write_bytes(path: Path, data: bytes, mode: int | None = None) -> None:
    """Write to a temp file in the same folder, fsync, rename: a reader (or a kill)
    sees the old file or the new one, never half of one."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        if mode is not None:
            os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_torch_save(state: dict[str, Any], path: Path) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(state, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if hasattr(value, "item"):
        return _jsonable(value.item())
    return value


def checkpoint_due(rounds: int, every: int, since: float, seconds: float) -> bool:
    """Whether a checkpoint is due after round ``rounds``: every ``every`` rounds (0:
    never by rounds), or once ``since`` seconds have passed since the last checkpoint when
    ``seconds`` > 0 (``checkpoint_every``, ``checkpoint_seconds``)."""
    return (every > 0 and rounds % every == 0) or (seconds > 0 and since >= seconds)
