"""One scene in any plain Python process, without Ray: ``mpo scene --connect HOST:PORT``.

The scene is the same ``SceneClient`` around the same ``SceneRunner`` that the Ray scene
worker hosts; both build it with ``make_scene_client``. What this module adds is what a
process of its own needs:

- the handshake: before playing, the scene asks the learner for its current weights and
  checks that they fit its env. The learner serves one actor per policy id; the ids must
  be those that one of the policy mappings (``kind``, ``team_kind``, ``agent``, with a
  population of ``n``) gives this env's agents, and each actor's input size, head and
  output size must fit the agents' spaces. A scene that does not fit is refused with one
  line before it plays (``SceneMismatch``). The env's config (``env_config``) is not in
  the weights: a learner trained on a non-default config must be given it (``--config``).
- a clean stop: the first SIGINT or SIGTERM finishes the episode in play, pushes it and
  everything queued, and returns; a second one abandons the episode in play (it is never
  sent); a third one kills the process the default way.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
from collections.abc import Callable
from typing import Any

import grpc

import envs
from learner.contract.client import LearnerClient, LearnerUnavailable
from learner.contract.config import TrainConfig
from learner.contract.problem import build_problem, opponent_pool, scripted_factory
from learner.contract.seating import Seating
from learner.contract.wire import decode_weights
from scene_workers.client import SceneClient
from scene_workers.handshake import LearnerRefused, first_weights, fit_mapping

log = logging.getLogger(__name__)


class EpisodeAbandoned(RuntimeError):
    """Raised inside the episode in play when it is abandoned."""


def make_scene_client(
    cfg: TrainConfig,
    scene_id: int,
    address: str,
    token: str,
    tls_ca: str = "",
    worker_id: str | None = None,
    env=None,
    connect_timeout: float = 120.0,
) -> SceneClient:
    """The scene ``scene_id`` of the run ``cfg``, connected to the learner at ``address``:
    the env (``env`` or a new one), the run's policy mapping, its seed and opponent pool."""
    problem = build_problem(cfg)
    if env is None:
        env = envs.make(cfg.env, **cfg.env_config)
    return SceneClient(
        env,
        problem.mapping,
        scene_id,
        cfg.seed,
        address,
        token,
        tls_ca,
        worker_id=worker_id,
        connect_timeout=connect_timeout,
        seating=league_seating(cfg, env, problem.mapping),
        credits=cfg.runtime.credits,
        **opponent_pool(cfg),
    )


def league_seating(cfg: TrainConfig, env, mapping) -> Seating | None:
    """How this scene plays the league's seats, or None when the run has no league."""
    if not cfg.league.enabled or cfg.algo == "maddpg":
        return None
    factory = scripted_factory(cfg) if cfg.league.scripted_ratio > 0 else None
    return Seating(list(env.possible_agents), mapping, factory)


# -- the handshake -------------------------------------------------------------
# -- the scene -----------------------------------------------------------------
class _WatchedEnv:
    """The scene's env as ``SceneRunner`` sees it, watched from outside: which episode is
    in play and at which step; ``on_end`` after each finished episode; ``abandon`` set
    makes the next step raise ``EpisodeAbandoned``. Everything else is the env's."""

    def __init__(self, env, on_end: Callable[[], None], abandon: threading.Event):
        self.env = env
        self.on_end = on_end
        self.abandon = abandon
        self.in_episode = False
        self.step_count = 0

    def __getattr__(self, name: str):
        return getattr(self.env, name)

    def reset(self, *args, **kwargs):
        out = self.env.reset(*args, **kwargs)
        self.in_episode, self.step_count = True, 0
        return out

    def step(self, actions):
        if self.abandon.is_set():
            raise EpisodeAbandoned(f"abandoned at step {self.step_count}")
        out = self.env.step(actions)
        self.step_count += 1
        if not self.env.agents:
            self.in_episode = False
            self.on_end()
        return out


class SceneHost:
    """One scene in this process, connected to a learner. ``connect()`` fetches the
    learner's weights and checks them against the env; ``run()`` plays until the learner's
    run is done, ``episodes`` episodes are played, or ``request_stop()``."""

    def __init__(
        self,
        address: str,
        token: str,
        env: str = "usv",
        scene_id: int = 0,
        seed: int = 0,
        episodes: int | None = None,
        tls_ca: str = "",
        env_config: dict[str, Any] | None = None,
        scripted_opponents: float | dict[str, float] = 0.0,
        worker_id: str | None = None,
        connect_timeout: float = 60.0,
        say: Callable[[str], None] = log.info,
    ):
        self.address, self.token, self.tls_ca = address, token, tls_ca
        self.env_name = env
        self.env_config = dict(env_config or {})
        self.scene_id, self.seed, self.episodes = scene_id, seed, episodes
        self.scripted_opponents = scripted_opponents
        self.worker_id = worker_id or f"scene-{scene_id}"
        self.connect_timeout = connect_timeout
        self.say = say
        self.client: SceneClient | None = None
        self.env: _WatchedEnv | None = None
        self.served_version = -1
        self.learner_done = False
        self.policies: dict[str, str] = {}  # agent -> policy id in this scene
        self.stop_requests = 0
        self.finishing: str | None = None  # the episode in play at the first stop request
        self.abandoned: str | None = None  # the episode in play at the second
        self._abandon = threading.Event()
        self._stopping = threading.Event()
        self._finished = 0

    def connect(self) -> None:
        """Fetch the learner's weights and build the scene they fit (``SceneMismatch``
        if none does, ``LearnerRefused`` for a refused token or no answer)."""
        env = envs.make(self.env_name, **self.env_config)
        probe = LearnerClient(self.address, self.token, self.tls_ca)
        try:
            self._wait_serving(probe)
            msg = first_weights(probe, self.worker_id, self.connect_timeout, self._stopping)
            version, served, done = decode_weights(msg)
            mode, population = fit_mapping(env, self.env_name, served)
        except BaseException:
            env.close()
            raise
        finally:
            probe.close()
        self.served_version, self.learner_done = version, done
        cfg = TrainConfig.from_dict(
            {
                "env": self.env_name,
                "env_config": self.env_config,
                "seed": self.seed,
                "policy_mapping": mode,
                "population": population,
                "scripted_opponents": self.scripted_opponents,
            }
        )
        self.env = _WatchedEnv(env, self._episode_ended, self._abandon)
        self.client = make_scene_client(
            cfg,
            self.scene_id,
            self.address,
            self.token,
            self.tls_ca,
            self.worker_id,
            env=self.env,
            connect_timeout=self.connect_timeout,
        )
        self.policies = dict(self.client.runner.policy_of)

    def _wait_serving(self, probe: LearnerClient) -> None:
        """Wait for the learner's health service to say SERVING (``LearnerRefused``, one
        line, when it does not in ``connect_timeout`` seconds or says NOT_SERVING)."""
        try:
            serving = probe.wait_serving(self.connect_timeout, self._stopping.is_set)
        except LearnerUnavailable as err:
            raise LearnerRefused(str(err)) from None
        if self._stopping.is_set():
            raise LearnerRefused(f"stopped while waiting for the learner at {self.address}")
        if not serving:
            raise LearnerRefused(
                f"the learner at {self.address} is not serving (NOT_SERVING): its run is "
                "over or it is stopping"
            )

    def _episode_ended(self) -> None:
        self._finished += 1
        if self.episodes is not None and self._finished >= self.episodes:
            self.client.stop()

    def run(self) -> dict[str, Any]:
        """Play and push episodes; returns the scene's counts and why it stopped:
        ``stopped`` is ``"episodes"``, ``"done"`` (the learner's run is over),
        ``"stopped"`` (asked to; the episode in play, ``finishing``, was finished),
        ``"abandoned"`` (asked twice; the episode in play was not sent) or
        ``"refused"`` (the learner refused the token or an episode)."""
        if self.client is None:
            self.connect()
        client = self.client
        if self.learner_done or self._stopping.is_set():
            client.client.close()
            stopped = "done" if self.learner_done else "stopped"
            return self._result(dict(client.stats), stopped)
        try:
            stats = client.run()
        except EpisodeAbandoned:
            stats = dict(client.stats)
        except grpc.RpcError as err:  # the first status call: token refused, or no answer
            raise LearnerRefused(
                f"the learner at {self.address} did not let the scene start "
                f"({err.code().name}: {err.details()})"
            ) from None
        if self.abandoned is not None:
            stopped = "abandoned"
        elif stats["refused"]:
            stopped = "refused"
        elif self.stop_requests:
            stopped = "stopped"
        elif self.episodes is not None and self._finished >= self.episodes:
            stopped = "episodes"
        elif client.done.is_set():
            stopped = "done"
        else:  # the client stopped itself: the learner refused its token mid-run
            stopped = "refused"
        return self._result(stats, stopped)

    def _result(self, stats: dict[str, Any], stopped: str) -> dict[str, Any]:
        runner = self.client.runner
        return {
            **stats,
            "stopped": stopped,
            "finishing": self.finishing,
            "abandoned": self.abandoned,
            "worker_id": self.worker_id,
            "scene_id": self.scene_id,
            "served_version": self.served_version,
            "version": runner.version,
        }

    def request_stop(self, why: str = "stop") -> None:
        """The first request finishes the episode in play and pushes it; the second
        abandons it (it is never sent) and stops at once."""
        self.stop_requests += 1
        client, env = self.client, self.env
        if client is None:
            self._stopping.set()
            self.say(f"{why}: stopping before the scene starts")
            return
        in_play = env.in_episode
        index = client.runner.episode_index - 1
        if self.stop_requests == 1:
            client.stop()
            if client.stats["weights_versions"] == 0:  # still waiting for the learner
                client.stop_event.set()
            if in_play:
                self.finishing = f"episode {index}"
                self.say(
                    f"{why}: finishing episode {index} (at step {env.step_count}) and "
                    "pushing it; signal again to abandon it"
                )
            else:
                self.say(f"{why}: stopping; no episode in play")
            return
        client.stop()
        client.stop_event.set()
        if in_play and not self._abandon.is_set():
            self.abandoned = f"episode {index} at step {env.step_count}"
            self._abandon.set()
            self.say(f"{why} again: abandoning episode {index} at step {env.step_count}")
        else:
            self.say(f"{why} again: stopping at once")


@contextlib.contextmanager
def _stop_on_signals(host: SceneHost):
    """SIGINT and SIGTERM ask ``host`` to stop; after the second, the default handlers
    are back. Only the main thread can install handlers; elsewhere this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    wanted = (signal.SIGINT, signal.SIGTERM)
    previous = {s: signal.getsignal(s) for s in wanted}

    def handler(signum, frame):
        host.request_stop(signal.Signals(signum).name)
        if host.stop_requests >= 2:
            for s, h in previous.items():
                signal.signal(s, h)

    for s in wanted:
        signal.signal(s, handler)
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def host_scene(
    address: str,
    token: str,
    env: str = "usv",
    scene_id: int = 0,
    seed: int = 0,
    episodes: int | None = None,
    tls_ca: str = "",
    **kwargs: Any,
) -> dict[str, Any]:
    """Host scene ``scene_id`` of env ``env`` in this process, connected to the learner at
    ``address`` (``HOST:PORT``) with the run ``token``, until the learner's run is done,
    ``episodes`` are played, or SIGINT/SIGTERM. ``kwargs`` go to ``SceneHost``
    (``env_config``, ``scripted_opponents``, ``worker_id``, ``connect_timeout``, ``say``).
    Returns ``SceneHost.run()``'s result."""
    host = SceneHost(address, token, env, scene_id, seed, episodes, tls_ca, **kwargs)
    with _stop_on_signals(host):
        host.connect()
        host.say(
            f"{host.worker_id}: scene {scene_id} of {env} connected to {address}; "
            f"weights version {host.served_version}; policies "
            + ", ".join(f"{a}={p}" for a, p in host.policies.items())
        )
        return host.run()
