"""The names of players, as trajectories carry them in ``policy_id`` and the league rates
them: ``"<pid>@latest"`` (the newest weights of policy ``pid``; its trajectories carry the
plain ``pid``), a frozen league snapshot ``"<pid>@v<n>"`` (taken after update ``n``), or
the env's scripted player in that policy's seat, ``"scripted:<pid>"``."""

from __future__ import annotations


def latest_id(pid: str) -> str:
    """Player id of policy ``pid``'s newest weights, e.g. ``"attacker@latest"``."""
    return f"{pid}@latest"


def snapshot_id(pid: str, version: int) -> str:
    """Player id of the snapshot of ``pid`` taken at update ``version``: ``"pid@v<n>"``."""
    return f"{pid}@v{version}"


def scripted_id(pid: str) -> str:
    """Player id of the env's scripted player in ``pid``'s seat: ``"scripted:<pid>"``."""
    return f"scripted:{pid}"


def parse_player(player: str) -> tuple[str, str, int | None]:
    """Split a player id into ``(kind, pid, version)``.

    Returns:
        ``("latest", pid, None)``, ``("snapshot", pid, version)`` or
        ``("scripted", pid, None)``.

    Raises:
        ValueError: ``player`` is none of the three forms.
    """
    if player.startswith("scripted:"):
        return "scripted", player.removeprefix("scripted:"), None
    pid, sep, tag = player.rpartition("@")
    if sep and pid and tag == "latest":
        return "latest", pid, None
    if sep and pid and tag.startswith("v") and tag[1:].isdigit():
        return "snapshot", pid, int(tag[1:])
    raise ValueError(
        f"player id {player!r}: expected '<pid>@latest', '<pid>@v<n>' or 'scripted:<pid>'"
    )


def parse_or_key_error(player: str) -> tuple[str, str, int | None]:
    """``parse_player`` that raises KeyError, as a lookup of a malformed id should."""
    try:
        return parse_player(player)
    except ValueError as err:
        raise KeyError(str(err)) from None
