"""2v2 soccer (Unity ML-Agents "Soccer", SPEC section 3) as a PettingZoo ``ParallelEnv``.

Two teams, blue and red, each a goalie and a striker, on the walled pitch of
``soccer.xml``. Blue defends the goal at -x and attacks +x; red the opposite. Touching
the ball kicks it along the contact direction (a bouncy MuJoCo contact, no scripted
impulse). An episode ends on a goal (termination) or after ``max_steps`` decision steps
(truncation).

Actions (discrete, pushes in the body frame):

- goalie ``Discrete(5)``: 0 noop, 1 forward, 2 back, 3 right, 4 left;
- striker ``Discrete(7)``: 0 noop, 1 forward, 2 back, 3 rotate+ (counter-clockwise,
  to the left), 4 rotate- (clockwise), 5 left, 6 right.

Observations: 112 float32 from 14 rays, see ``envs/soccer/rays.py``.

Rewards (``infos[agent]["reward_terms"]``): ``scored``, ``conceded``, ``existential``
(ML-Agents' SoccerTwos) and the potential-based shaping terms ``ball_progress`` (the ball
nearer the goal the team attacks), ``ball_approach`` (a striker nearer the ball) and
``ball_guard`` (a goalie nearer the line from its goal to the ball), 0 unless their config
scales are set.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium
import mujoco
import numpy as np
from pettingzoo import ParallelEnv

from envs.soccer.config import SoccerConfig
from envs.soccer.rays import OBS_SIZE, RaySensor, tag_tables

MODEL_PATH = Path(__file__).with_name("soccer.xml")

# Names in soccer.xml.
TEAMS = ("blue", "red")
AGENTS = ("blue_goalie", "blue_striker", "red_goalie", "red_striker")
BALL_BODY = "ball"
BALL_GEOM = "ball"
BALL_JOINTS = ("ball_x", "ball_y", "ball_rot")
WALL_GEOMS = (
    "wall_north",
    "wall_south",
    "wall_west_n",
    "wall_west_s",
    "wall_east_n",
    "wall_east_s",
)
GOAL_GEOMS = {  # the goal each team defends: blue at -x, red at +x
    team: tuple(f"{team}_goal_{part}" for part in ("back", "side_n", "side_s", "mouth"))
    for team in TEAMS
}
CAMERA = "top"
# Per agent: body, geom and site share the agent's name; joints are <agent>_x/_y/_yaw;
# motors are <agent>_forward/_left (and <agent>_turn for strikers).

HALF_LENGTH = 16.0  # goal lines at x = +-16
GOAL_HALF_WIDTH = 3.0
BALL_RADIUS = 0.35
PHYSICS_DT = 0.01  # <option timestep>

N_ACTIONS = {"goalie": 5, "striker": 7}
# (forward, left, turn) motor commands of each action, in [-1, 1] (the gears scale them).
GOALIE_MOVES = np.array([[0, 0], [1, 0], [-1, 0], [0, -1], [0, 1]], dtype=np.float64)
STRIKER_MOVES = np.array(
    [[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 0, 1], [0, 0, -1], [0, 1, 0], [0, -1, 0]],
    dtype=np.float64,
)

# Spawn points of blue (red is mirrored through the centre): (x, y, half-range of the
# x jitter, half-range of the y jitter, half-range of the heading jitter) at jitter 1.
SPAWN = {"goalie": (-14.0, 0.0, 0.5, 2.0, 0.0), "striker": (-6.0, 0.0, 2.0, 5.0, 0.3)}

NO_GOAL, BLUE_SCORED, RED_SCORED = 0, 1, 2
EVENTS = (NO_GOAL, BLUE_SCORED, RED_SCORED)


def agent_kind(agent: str) -> str:
    """``"goalie"`` or ``"striker"``, read from the agent's name."""
    _check_agent(agent)
    return agent.split("_")[1]


def agent_team(agent: str) -> str:
    """``"blue"`` or ``"red"``, read from the agent's name."""
    _check_agent(agent)
    return agent.split("_")[0]


def _check_agent(agent: Any) -> None:
    if agent not in AGENTS:
        raise ValueError(f"soccer: unknown agent {agent!r}; agents: {', '.join(AGENTS)}")


# Reward terms: each is 1.0 when its event happens to ``team`` in this step, else 0.0;
# the config holds the scales (``<kind>_<term>``).
def _term_scored(team: str, event: int) -> float:
    return float(event == (BLUE_SCORED if team == "blue" else RED_SCORED))


def _term_conceded(team: str, event: int) -> float:
    return float(event == (RED_SCORED if team == "blue" else BLUE_SCORED))


def _term_existential(team: str, event: int) -> float:
    return 1.0


REWARD_TERMS = {
    "scored": _term_scored,
    "conceded": _term_conceded,
    "existential": _term_existential,
}
# Potential-based shaping terms, computed per step from the state (0 unless configured).
SHAPING_TERMS = ("ball_progress", "ball_approach", "ball_guard")


class SoccerEnv(ParallelEnv):
    """2v2 soccer; ``SoccerEnv(render_mode=None, **config)`` with ``SoccerConfig`` fields."""

    # version 0: ML-Agents' rewards; the shaping terms (off by default) leave it unchanged
    metadata = {"render_modes": ["rgb_array"], "name": "soccer_v0", "version": 0, "render_fps": 20}

    def __init__(self, render_mode: str | None = None, **config: Any) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(
                f"soccer: render_mode must be None or 'rgb_array', got {render_mode!r}"
            )
        self.config = SoccerConfig.from_kwargs(**config)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.dt)}
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []

        self.model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._ball_qpos = m.jnt_qposadr[m.joint(BALL_JOINTS[0]).id]
        self._ball_qpos_y = m.jnt_qposadr[m.joint(BALL_JOINTS[1]).id]
        self._qpos_x = np.array([m.jnt_qposadr[m.joint(f"{a}_x").id] for a in AGENTS])
        self._qpos_y = np.array([m.jnt_qposadr[m.joint(f"{a}_y").id] for a in AGENTS])
        self._qpos_yaw = np.array([m.jnt_qposadr[m.joint(f"{a}_yaw").id] for a in AGENTS])
        self._body_ids = np.array([m.body(a).id for a in AGENTS])
        self._goal_x = HALF_LENGTH + BALL_RADIUS  # the ball is wholly over the line

        def geoms(names: tuple[str, ...]) -> list[int]:
            return [m.geom(n).id for n in names]

        tables = tag_tables(
            m.ngeom,
            ball=geoms((BALL_GEOM,)),
            walls=geoms(WALL_GEOMS),
            goals={t: geoms(GOAL_GEOMS[t]) for t in TEAMS},
            players={t: geoms(tuple(a for a in AGENTS if a.startswith(t))) for t in TEAMS},
            teams=TEAMS,
        )
        teams = np.array([TEAMS.index(agent_team(a)) for a in AGENTS])
        self._sensor = RaySensor(
            m,
            self._body_ids,
            self._qpos_yaw,
            teams,
            tables,
            ball_geom=m.geom(BALL_GEOM).id,
            ray_length=self.config.ray_length,
        )

        self._n_actions = tuple(N_ACTIONS[agent_kind(a)] for a in AGENTS)
        self._ctrl_table = self._build_ctrl_table()
        self._observation_spaces = {
            a: gymnasium.spaces.Box(0.0, 1.0, shape=(OBS_SIZE,), dtype=np.float32) for a in AGENTS
        }
        self._action_spaces = {
            a: gymnasium.spaces.Discrete(n) for a, n in zip(AGENTS, self._n_actions, strict=True)
        }
        self._build_reward_tables()
        self._build_shaping()
        self._rng = np.random.default_rng()
        self._steps = 0
        self._renderer: mujoco.Renderer | None = None
        self._scene_option: mujoco.MjvOption | None = None

    # ------------------------------------------------------------------ spaces
    @property
    def dt(self) -> float:
        """Seconds of play per decision step."""
        return PHYSICS_DT * self.config.frame_skip

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        _check_agent(agent)
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        _check_agent(agent)
        return self._action_spaces[agent]

    def agent_kind(self, agent: str) -> str:
        """``"goalie"`` or ``"striker"``."""
        return agent_kind(agent)

    def agent_team(self, agent: str) -> str:
        """``"blue"`` or ``"red"``."""
        return agent_team(agent)

    # ------------------------------------------------------------------ API
    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        """Spawn the players in their halves and the ball near the centre, with jitter."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        m, d, cfg, rng = self.model, self.data, self.config, self._rng
        mujoco.mj_resetData(m, d)
        for i, agent in enumerate(AGENTS):
            x, y, jx, jy, jyaw = SPAWN[agent_kind(agent)]
            u = rng.uniform(-1.0, 1.0, size=3) * cfg.spawn_jitter
            sign = 1.0 if agent_team(agent) == "blue" else -1.0
            d.qpos[self._qpos_x[i]] = sign * (x + jx * u[0])
            d.qpos[self._qpos_y[i]] = sign * (y + jy * u[1])
            d.qpos[self._qpos_yaw[i]] = (0.0 if sign > 0 else np.pi) + jyaw * u[2]
        bx, by = rng.uniform(-1.0, 1.0, size=2) * cfg.ball_jitter
        d.qpos[self._ball_qpos] = bx
        d.qpos[self._ball_qpos_y] = by
        mujoco.mj_forward(m, d)
        self._steps = 0
        self.agents = list(AGENTS)
        return self.observations(), {a: {} for a in AGENTS}

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Apply one action per agent, advance ``frame_skip`` physics steps, observe."""
        index = self._action_indices(actions)  # validates everything before any change
        m, d = self.model, self.data
        before = self._shaping_distances() if self._shaped else None
        d.ctrl[:] = self._ctrl_table[index]
        mujoco.mj_step(m, d, nstep=self.config.frame_skip)
        mujoco.mj_kinematics(m, d)  # geom poses of the final state, for the rays
        self._steps += 1

        ball_x = d.qpos[self._ball_qpos]
        if ball_x > self._goal_x:
            event = BLUE_SCORED
        elif ball_x < -self._goal_x:
            event = RED_SCORED
        else:
            event = NO_GOAL
        terminated = event != NO_GOAL
        truncated = not terminated and self._steps >= self.config.max_steps

        obs_all = self._sensor.observe(d)
        obs = {a: obs_all[i] for i, a in enumerate(AGENTS)}
        rewards = dict(self._rewards[event])
        terms = self._terms[event]
        infos = {a: {"reward_terms": dict(terms[a])} for a in AGENTS}
        if before is not None:
            self._add_shaping(before, rewards, infos)
        if terminated or truncated:
            for a in AGENTS:
                infos[a].update(self._final[event][a])
            self.agents = []
        return (
            obs,
            rewards,
            dict.fromkeys(AGENTS, terminated),
            dict.fromkeys(AGENTS, truncated),
            infos,
        )

    def place(
        self,
        name: str,
        x: float,
        y: float,
        yaw: float | None = None,
        velocity: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        """Put a player (or ``"ball"``) at ``(x, y)``, facing ``yaw`` (radians).

        For hand-made scenes and tests; call ``reset`` first, then ``observations()``.
        """
        d = self.data
        if name == BALL_BODY:
            qx, qy, qyaw = (self.model.jnt_qposadr[self.model.joint(j).id] for j in BALL_JOINTS)
        else:
            _check_agent(name)
            i = AGENTS.index(name)
            qx, qy, qyaw = self._qpos_x[i], self._qpos_y[i], self._qpos_yaw[i]
        dof = self.model.jnt_dofadr[self.model.joint(f"{name}_x").id]
        d.qpos[qx], d.qpos[qy] = x, y
        if yaw is not None:
            d.qpos[qyaw] = yaw
        d.qvel[dof : dof + 3] = (velocity[0], velocity[1], 0.0)
        mujoco.mj_forward(self.model, d)

    def observations(self) -> dict[str, np.ndarray]:
        """The observations of the current state (what ``step`` would return)."""
        obs = self._sensor.observe(self.data)
        return {a: obs[i] for i, a in enumerate(AGENTS)}

    def render(self) -> np.ndarray | None:
        """A top-down frame, uint8 ``(render_height, render_width, 3)``."""
        if self.render_mode != "rgb_array":
            warnings.warn("soccer: render() needs render_mode='rgb_array'", stacklevel=2)
            return None
        if self._renderer is None:
            # Takes effect only if mujoco was not imported yet (envs.soccer sets it too).
            os.environ.setdefault("MUJOCO_GL", "egl")
            self._renderer = mujoco.Renderer(
                self.model, height=self.config.render_height, width=self.config.render_width
            )
            self._scene_option = mujoco.MjvOption()
            self._scene_option.geomgroup[:4] = 1  # group 3: floor, lines, noses
        self._renderer.update_scene(self.data, camera=CAMERA, scene_option=self._scene_option)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------ internals
    def _action_indices(self, actions: Mapping[str, Any]) -> tuple[int, ...]:
        if not isinstance(actions, Mapping):
            raise ValueError(f"soccer: actions must be a dict, got {type(actions).__name__}")
        if not self.agents:
            raise ValueError("soccer: the episode is over (or not started); call reset()")
        if len(actions) != len(AGENTS) or any(a not in self._action_spaces for a in actions):
            for agent in actions:
                if agent not in self._action_spaces:
                    raise ValueError(
                        f"soccer: action for unknown agent {agent!r}; agents: {', '.join(AGENTS)}"
                    )
            missing = [a for a in AGENTS if a not in actions]
            raise ValueError(f"soccer: no action for agent(s) {', '.join(missing)}")
        out = []
        for agent, n in zip(AGENTS, self._n_actions, strict=True):
            a = actions[agent]
            if type(a) is int:
                v = a
            elif isinstance(a, np.integer):
                v = int(a)
            else:
                v = _as_int(agent, a)
            if not 0 <= v < n:
                raise ValueError(
                    f"soccer: action of {agent} out of range: must be in [0, {n}), got {v}"
                )
            out.append(v)
        return tuple(out)

    def _build_ctrl_table(self) -> np.ndarray:
        """``ctrl`` for every joint action, indexed by the 4 agents' actions."""
        m = self.model
        table = np.zeros((*self._n_actions, m.nu))
        for i, agent in enumerate(AGENTS):
            kind = agent_kind(agent)
            moves = GOALIE_MOVES if kind == "goalie" else STRIKER_MOVES
            motors = ("forward", "left", "turn")[: moves.shape[1]]
            ids = [m.actuator(f"{agent}_{motor}").id for motor in motors]
            shape = [1] * len(AGENTS) + [len(ids)]
            shape[i] = moves.shape[0]
            table[..., ids] = moves.reshape(shape)
        return table

    def _build_shaping(self) -> None:
        """Per-agent constants of the potential-based shaping terms (config ``*_ball_*``)."""
        cfg = self.config
        strikers = np.array([agent_kind(a) == "striker" for a in AGENTS])
        self._progress_scale = np.where(
            strikers, cfg.striker_ball_progress, cfg.goalie_ball_progress
        )
        self._approach_scale = np.where(strikers, cfg.striker_ball_approach, 0.0)
        self._guard_scale = np.where(strikers, 0.0, cfg.goalie_ball_guard)
        self._guarding = bool(self._guard_scale.any())
        self._no_guard = np.zeros(len(AGENTS))
        self._shaped = bool(
            self._progress_scale.any() or self._approach_scale.any() or self._guard_scale.any()
        )
        # x of the centre of the goal each agent's team attacks: blue attacks +x.
        self._attack_x = np.array(
            [HALF_LENGTH if agent_team(a) == "blue" else -HALF_LENGTH for a in AGENTS]
        )

    def _shaping_distances(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per agent (metres): the ball's distance from the goal its team attacks, the
        agent's distance from the ball, and the agent's distance from the segment between
        the centre of the goal its team defends and the ball."""
        q = self.data.qpos
        bx, by = q[self._ball_qpos], q[self._ball_qpos_y]
        px, py = q[self._qpos_x], q[self._qpos_y]
        to_goal = np.hypot(bx - self._attack_x, by)
        to_ball = np.hypot(px - bx, py - by)
        guard = self._guard_distances(px, py, bx, by) if self._guarding else self._no_guard
        return to_goal, to_ball, guard

    def _guard_distances(self, px, py, bx: float, by: float) -> np.ndarray:
        """Distances of the players at (px, py) from the segment from the centre of the goal
        each defends, (-attack_x, 0), to the ball (bx, by)."""
        gx = -self._attack_x
        sx, sy = bx - gx, by
        length2 = sx * sx + sy * sy
        t = ((px - gx) * sx + py * sy) / np.maximum(length2, 1e-12)
        np.clip(t, 0.0, 1.0, out=t)
        return np.hypot(px - (gx + t * sx), py - t * sy)

    def _add_shaping(self, before: tuple[np.ndarray, ...], rewards: dict, infos: dict):
        """Add F = gamma * Phi(s') - Phi(s) = scale * (d_before - gamma * d_now) for each
        shaping term to ``rewards`` and ``infos[agent]["reward_terms"]``."""
        gamma = self.config.shaping_gamma
        now = self._shaping_distances()
        progress = self._progress_scale * (before[0] - gamma * now[0])
        approach = self._approach_scale * (before[1] - gamma * now[1])
        guard = (
            self._guard_scale * (before[2] - gamma * now[2]) if self._guarding else self._no_guard
        )
        for i, a in enumerate(AGENTS):
            terms = infos[a]["reward_terms"]
            terms["ball_progress"] = float(progress[i])
            terms["ball_approach"] = float(approach[i])
            terms["ball_guard"] = float(guard[i])
            rewards[a] += float(progress[i] + approach[i] + guard[i])

    def _build_reward_tables(self) -> None:
        """Rewards, reward terms and last-step infos for each event, computed once."""
        cfg = self.config
        self._rewards, self._terms, self._final = {}, {}, {}
        for event in EVENTS:
            rewards, terms, final = {}, {}, {}
            for agent in AGENTS:
                kind, team = agent_kind(agent), agent_team(agent)
                terms[agent] = {
                    name: getattr(cfg, f"{kind}_{name}") * term(team, event) + 0.0  # no -0.0
                    for name, term in REWARD_TERMS.items()
                } | dict.fromkeys(SHAPING_TERMS, 0.0)
                rewards[agent] = float(sum(terms[agent].values()))
                scored = _term_scored(team, event) > 0
                conceded = _term_conceded(team, event) > 0
                outcome = "scored" if scored else "conceded" if conceded else "timeout"
                success = scored if kind == "striker" else not conceded
                final[agent] = {"success": success, "outcome": outcome}
            self._rewards[event], self._terms[event], self._final[event] = rewards, terms, final


def _as_int(agent: str, a: Any) -> int:
    """An action given as a float, a 0-d or 1-element array: its integer value, or ValueError."""
    if isinstance(a, (bool, np.bool_)):
        raise ValueError(f"soccer: action of {agent} must be an integer, got {a!r}")
    try:
        arr = np.asarray(a)
    except Exception as exc:  # any conversion failure is bad input
        raise ValueError(f"soccer: action of {agent} must be an integer, got {a!r}") from exc
    if arr.size != 1:
        raise ValueError(f"soccer: action of {agent} must be one integer, got shape {arr.shape}")
    if arr.dtype.kind in "iu":
        return int(arr.reshape(()))
    if arr.dtype.kind == "f":
        v = float(arr.reshape(()))
        if not np.isfinite(v):
            raise ValueError(f"soccer: action of {agent} must be finite, got {v}")
        if v != int(v):
            raise ValueError(f"soccer: action of {agent} must be an integer, got {v}")
        return int(v)
    raise ValueError(f"soccer: action of {agent} must be an integer, got {a!r}")
