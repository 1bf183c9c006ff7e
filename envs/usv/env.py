"""The USV duel as a PettingZoo ``ParallelEnv`` on MuJoCo (model: ``usv.xml`` beside this file)."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported: headless rendering

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium import spaces  # noqa: E402
from pettingzoo import ParallelEnv  # noqa: E402

from envs.usv import rewards  # noqa: E402
from envs.usv.actions import check_keys, checked_action, throttle  # noqa: E402
from envs.usv.config import USVConfig  # noqa: E402

MODEL_PATH = Path(__file__).with_name("usv.xml")

VERSION = 1
"""Version of the env's dynamics, observation and rewards (``USVDuelEnv``'s docstring lists
what changed); also ``metadata["version"]``, and the ``_v1`` of ``metadata["name"]``."""

# Names in usv.xml.
ATTACKER = "attacker"
DEFENDER = "defender"
AGENTS = (ATTACKER, DEFENDER)
BODIES = {ATTACKER: "attacker", DEFENDER: "defender"}
JOINTS = {a: (f"{a}_x", f"{a}_y", f"{a}_yaw") for a in AGENTS}
CENTRE_SITES = {a: f"{a}_centre" for a in AGENTS}
STERN_SITES = {a: f"{a}_stern" for a in AGENTS}
SURGE_ACTUATORS = {a: f"{a}_surge" for a in AGENTS}
SWAY_ACTUATORS = {a: f"{a}_sway" for a in AGENTS}
VELOCITY_SENSORS = {a: f"{a}_velocity" for a in AGENTS}
GYRO_SENSORS = {a: f"{a}_gyro" for a in AGENTS}
TARGET_SITE = "target"
CAMERA = "top"

# The arena (metres) and the scales of the observation.
ARENA_SIZE = 100.0
TARGET = (50.0, 50.0)
POS_SCALE = 50.0
"""Positions and distances in the observation are divided by half the arena size."""
VEL_SCALE = 5.0
"""Velocities in the observation are divided by 5 m/s (about the default top speed)."""

# Spawn areas (SPEC section 2): a coordinate in one of two strips, the other in a span, or
# mirrored (the two coordinates swapped).
SPAWN = {
    ATTACKER: ((15.0, 20.0), (80.0, 85.0), (15.0, 85.0)),
    DEFENDER: ((35.0, 40.0), (60.0, 65.0), (35.0, 65.0)),
}

OBS_SLOTS = (
    "target_f",
    "target_l",
    "own_cos_yaw",
    "own_sin_yaw",
    "own_surge",
    "own_sway",
    "own_target_distance",
    "enemy_visible",
    "enemy_rel_f",
    "enemy_rel_l",
    "enemy_rel_vf",
    "enemy_rel_vl",
    "time_left",
)
"""Names of the observation's slots, in order (``USVDuelEnv``'s docstring says what each is)."""
_OBS_HIGH = np.array([2, 2, 1, 1, 10, 10, 2, 1, 3, 3, 20, 20, 1], dtype=np.float32)
_OBS_LOW = -_OBS_HIGH
_OBS_LOW[[6, 7, 12]] = 0.0
_NO_ENEMY = (0.0, 0.0, 0.0, 0.0, 0.0)


class USVDuelEnv(ParallelEnv):
    """Attacker and defender boats on a 100 m x 100 m patch of water, target at (50, 50).

    The attacker wins by getting within ``target_radius`` (5 m) of the target, the defender by
    getting within ``capture_radius`` (5 m) of the attacker or by surviving ``max_steps``
    decision steps (outcome ``timeout``; a termination, not a truncation: it pays an outcome
    and the observation's ``time_left`` shows it coming). A boat that leaves the arena loses
    (the other wins); hull contact (``collision_distance``, 2 m, checked after capture) ends
    the episode as a loss for both. ``envs/usv/rewards.py`` gives the order in which these
    are checked.

    Agents ``attacker`` and ``defender``; ``agent_kind(a)`` is the agent's name and
    ``agent_team(a)`` is ``""`` (no teams).

    Action, both agents: ``Box(-1, 1, (2,), float32)``. Throttle = min_throttle + (1 -
    min_throttle) * (clip(a0, -1, 1) + 1) / 2 (``throttle()``; with min_throttle 0.2, a0 = -1
    gives 0.2 and a0 = +1 full) times the boat's max thrust (no brake, no reverse); rudder =
    clip(a1, -1, 1) times 40 degrees. The thrust acts at the stern, turned by the rudder: a
    positive rudder turns the boat to port (counter-clockwise, yaw increasing). Finite
    out-of-range values are clipped; a wrong shape, NaN or inf raises ``ValueError`` and
    leaves the env untouched.

    Observation, both agents: ``Box((13,), float32)``, local (names: ``OBS_SLOTS``). Vectors
    are in the boat's own frame (f: forward along the bow, l: to port), which makes "steer to
    the target" and "turn towards the enemy" nearly linear in the input; the world heading is
    kept, so the world position is still determined (own - target = -R(heading) [target_f,
    target_l]).
    Positions are divided by 50 m (``POS_SCALE``), velocities by 5 m/s (``VEL_SCALE``):

    ====  ======================  =====================================================
    slot  name                    value
    ====  ======================  =====================================================
    0     target_f                (target - own position), forward component / 50
    1     target_l                (target - own position), port component / 50
    2     own_cos_yaw             cos(heading), heading from the world x axis (east)
    3     own_sin_yaw             sin(heading)
    4     own_surge               own velocity, forward component / 5
    5     own_sway                own velocity, port component / 5
    6     own_target_distance     d(self, target) / 50
    7     enemy_visible           1 if d(self, enemy) <= obs_range, else 0
    8     enemy_rel_f             (enemy - own position), forward / 50, 0 when not visible
    9     enemy_rel_l             (enemy - own position), port / 50, 0 when not visible
    10    enemy_rel_vf            (enemy - own velocity), forward / 5, 0 when not visible
    11    enemy_rel_vl            (enemy - own velocity), port / 5, 0 when not visible
    12    time_left               1 - steps / max_steps: 1 at reset, 0 at the last step
    ====  ======================  =====================================================

    Rewards: named terms (``rewards.ATTACKER_TERMS``, ``rewards.DEFENDER_TERMS``) weighted by
    ``config.reward_scales``, each reported per step in ``infos[agent]["reward_terms"]``. At
    an agent's last step ``infos[agent]`` also holds ``success`` (it won) and ``outcome``.

    The progress terms ``target_progress``, ``closing`` and ``guard`` are potential-based for
    the learner's discount: F = gamma * Phi(s') - Phi(s), Phi = -scale * distance (``guard``:
    +scale * d(attacker, target)), gamma = ``config.shaping_gamma`` (set it to the learner's
    gamma).

    Config: the keyword arguments are the fields of ``USVConfig``; ``render_mode`` may be
    ``None`` or ``"rgb_array"`` (frames from the top-down camera).

    Versions (``VERSION``, ``metadata["version"]``): v0 (``usv_duel_v0``): throttle =
    clamp(a0, min_throttle, 1), so all a0 <= 0.2 act alike; progress terms d_before - d_now
    (potential-based only for gamma = 1); the timeout a truncation; 12 observation floats.
    v1 (``usv_duel_v1``): throttle over the whole range of a0; progress terms d_before -
    shaping_gamma * d_now; the timeout a termination; 13 floats (slot 12 ``time_left``).
    Policies trained on v0 do not fit v1 (13 inputs, not 12).
    """

    metadata = {
        "name": "usv_duel_v1",
        "version": VERSION,
        "render_modes": ["rgb_array"],
        "render_fps": 10,
    }

    def __init__(self, render_mode: str | None = None, **config: Any) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"usv: render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.config = USVConfig.from_kwargs(**config)
        self.render_mode = render_mode
        decision_period = self.config.timestep * self.config.frame_skip
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / decision_period))}
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []

        self.model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
        self.model.opt.timestep = self.config.timestep
        self.data = mujoco.MjData(self.model)
        self._check_layout()
        # Views into mjData (valid for the env's life) and constants of the step.
        self._qpos = self.data.qpos
        self._qvel = self.data.qvel
        self._ctrl = self.data.ctrl
        cfg = self.config
        self._thrust = (cfg.attacker_max_thrust, cfg.defender_max_thrust)
        self._min_throttle = cfg.min_throttle
        self._max_rudder = math.radians(cfg.max_rudder_deg)
        self._scales = cfg.reward_scales
        self._gamma = cfg.shaping_gamma

        self._action_spaces = {a: spaces.Box(-1.0, 1.0, (2,), np.float32) for a in AGENTS}
        self._observation_spaces = {a: spaces.Box(_OBS_LOW, _OBS_HIGH) for a in AGENTS}
        self._rng: np.random.Generator | None = None
        self._steps = 0
        self._distances = (0.0, 0.0)  # d(attacker, target), d(attacker, defender) last step
        self._renderer: mujoco.Renderer | None = None

    def _check_layout(self) -> None:
        """The step reads qpos/qvel as [ax, ay, ayaw, dx, dy, dyaw] and ctrl as
        [a_surge, a_sway, d_surge, d_sway]; fail loudly if usv.xml no longer matches."""
        m = self.model
        qpos = [m.joint(j).qposadr[0] for a in AGENTS for j in JOINTS[a]]
        dofs = [m.joint(j).dofadr[0] for a in AGENTS for j in JOINTS[a]]
        acts = [m.actuator(n[a]).id for a in AGENTS for n in (SURGE_ACTUATORS, SWAY_ACTUATORS)]
        if qpos != list(range(6)) or dofs != list(range(6)) or acts != list(range(4)):
            raise RuntimeError("usv: usv.xml joint/actuator order differs from the env's")

    # ---- PettingZoo API ------------------------------------------------------------------

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_spaces[self._known(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_spaces[self._known(agent)]

    def agent_kind(self, agent: str) -> str:
        """``"attacker"`` or ``"defender"`` (the agent's name)."""
        return self._known(agent)

    def agent_team(self, agent: str) -> str:
        """``""``: the duel has no teams."""
        self._known(agent)
        return ""

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        if seed is not None or self._rng is None:
            self._rng = np.random.default_rng(seed)
        u = self._rng.random(10)
        mujoco.mj_resetData(self.model, self.data)
        ax, ay = _spawn(SPAWN[ATTACKER], u[0], u[1], u[2], u[3])
        dx, dy = _spawn(SPAWN[DEFENDER], u[5], u[6], u[7], u[8])
        self._qpos[:] = (ax, ay, math.pi * (2.0 * u[4] - 1.0), dx, dy, math.pi * (2.0 * u[9] - 1.0))
        mujoco.mj_forward(self.model, self.data)
        self._steps = 0
        self.agents = list(AGENTS)
        obs_a, obs_d, (d_target, d_pair, _, _) = self._observe()
        self._distances = (d_target, d_pair)  # for the progress terms
        return {ATTACKER: obs_a, DEFENDER: obs_d}, {ATTACKER: {}, DEFENDER: {}}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise ValueError("usv: step() called with no live agents; call reset() first")
        if len(actions) != 2 or ATTACKER not in actions or DEFENDER not in actions:
            check_keys(actions, AGENTS)
        a0, a1 = checked_action(actions, ATTACKER)
        b0, b1 = checked_action(actions, DEFENDER)
        # All input is valid: now touch the state.
        lo, rmax, ctrl = self._min_throttle, self._max_rudder, self._ctrl
        thrust = self._thrust[0] * throttle(a0, lo)
        rudder = rmax * min(max(a1, -1.0), 1.0)
        ctrl[0] = thrust * math.cos(rudder)
        ctrl[1] = -thrust * math.sin(rudder)  # thrust turned to starboard: the bow goes to port
        thrust = self._thrust[1] * throttle(b0, lo)
        rudder = rmax * min(max(b1, -1.0), 1.0)
        ctrl[2] = thrust * math.cos(rudder)
        ctrl[3] = -thrust * math.sin(rudder)
        mujoco.mj_step(self.model, self.data, self.config.frame_skip)
        self._steps += 1
        return self._transition()

    def render(self) -> np.ndarray | None:
        """An RGB frame (H, W, 3) uint8 from the top-down camera, or None without render_mode."""
        if self.render_mode is None:
            return None
        if self._renderer is None:
            cfg = self.config
            self._renderer = mujoco.Renderer(self.model, cfg.render_height, cfg.render_width)
        mujoco.mj_forward(self.model, self.data)  # kinematics of the current state
        self._renderer.update_scene(self.data, camera=CAMERA)
        return self._renderer.render()

    def positions(self) -> dict[str, tuple[float, float]]:
        """World (x, y) of each boat in metres (east, north), for trajectory plots."""
        x0, y0, _, x1, y1, _ = self._qpos.tolist()
        return {ATTACKER: (x0, y0), DEFENDER: (x1, y1)}

    def plot_layout(self) -> dict[str, Any]:
        """What a top-down plot draws besides the boats: arena bounds and target circle."""
        return {
            "bounds": (0.0, ARENA_SIZE, 0.0, ARENA_SIZE),
            "circles": [{"centre": TARGET, "radius": self.config.target_radius, "label": "target"}],
        }

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ---- internals -----------------------------------------------------------------------

    def _known(self, agent: str) -> str:
        if agent not in AGENTS:
            raise ValueError(f"usv: unknown agent {agent!r}; agents are {list(AGENTS)}")
        return agent

    def _observe(self) -> tuple[np.ndarray, np.ndarray, tuple[float, ...]]:
        """Both observations and the quantities the rules need."""
        x0, y0, h0, x1, y1, h1 = self._qpos.tolist()
        u0, v0, _, u1, v1, _ = self._qvel.tolist()
        cx, cy = TARGET
        ps, vs = 1.0 / POS_SCALE, 1.0 / VEL_SCALE
        time_left = 1.0 - self._steps / self.config.max_steps
        c0, s0, c1, s1 = math.cos(h0), math.sin(h0), math.cos(h1), math.sin(h1)
        tx0, ty0, tx1, ty1 = cx - x0, cy - y0, cx - x1, cy - y1  # boat -> target, world
        d_target0 = math.hypot(tx0, ty0)
        d_target1 = math.hypot(tx1, ty1)
        rx, ry = x1 - x0, y1 - y0
        rvx, rvy = u1 - u0, v1 - v0
        d_pair = math.hypot(rx, ry)
        if d_pair <= self.config.obs_range:  # enemy, relative, in each boat's own frame
            e0 = (
                1.0,
                (rx * c0 + ry * s0) * ps,
                (ry * c0 - rx * s0) * ps,
                (rvx * c0 + rvy * s0) * vs,
                (rvy * c0 - rvx * s0) * vs,
            )
            e1 = (
                1.0,
                -(rx * c1 + ry * s1) * ps,
                -(ry * c1 - rx * s1) * ps,
                -(rvx * c1 + rvy * s1) * vs,
                -(rvy * c1 - rvx * s1) * vs,
            )
        else:
            e0 = e1 = _NO_ENEMY
        obs_a = np.array(
            ((tx0 * c0 + ty0 * s0) * ps, (ty0 * c0 - tx0 * s0) * ps, c0, s0,
             (u0 * c0 + v0 * s0) * vs, (v0 * c0 - u0 * s0) * vs, d_target0 * ps, *e0, time_left),
            dtype=np.float32,
        )  # fmt: skip
        obs_d = np.array(
            ((tx1 * c1 + ty1 * s1) * ps, (ty1 * c1 - tx1 * s1) * ps, c1, s1,
             (u1 * c1 + v1 * s1) * vs, (v1 * c1 - u1 * s1) * vs, d_target1 * ps, *e1, time_left),
            dtype=np.float32,
        )  # fmt: skip
        out0 = not (0.0 <= x0 <= ARENA_SIZE and 0.0 <= y0 <= ARENA_SIZE)
        out1 = not (0.0 <= x1 <= ARENA_SIZE and 0.0 <= y1 <= ARENA_SIZE)
        return obs_a, obs_d, (d_target0, d_pair, out0, out1)

    def _transition(self) -> tuple[dict, dict, dict, dict, dict]:
        obs_a, obs_d, (d_target, d_pair, out0, out1) = self._observe()
        s, gamma = self._scales, self._gamma
        before_target, before_pair = self._distances
        self._distances = (d_target, d_pair)
        approach = rewards.progress(before_target, d_target, gamma)  # the attacker's, to target
        terms_a = {
            "target_distance": s.target_distance * rewards.target_distance(d_target),
            "defender_proximity": s.defender_proximity * rewards.defender_proximity(d_pair),
            "target_progress": s.target_progress * approach,
            "win": 0.0,
            "lose": 0.0,
            "out_of_bounds": 0.0,
            "collision": 0.0,
        }
        terms_d = {
            "attacker_distance": s.attacker_distance * rewards.attacker_distance(d_pair),
            "closing": s.closing * rewards.progress(before_pair, d_pair, gamma),
            "guard": -s.guard * approach,
            "win": 0.0,
            "lose": 0.0,
            "out_of_bounds": 0.0,
            "collision": 0.0,
        }
        info_a = {"reward_terms": terms_a}
        info_d = {"reward_terms": terms_d}
        done = False
        cfg = self.config
        if (
            out0
            or out1
            or d_target <= cfg.target_radius
            or d_pair <= cfg.capture_radius
            or d_pair <= cfg.collision_distance
            or self._steps >= cfg.max_steps
        ):
            ending = rewards.resolve_outcome(
                out0,
                out1,
                d_target,
                d_pair,
                self._steps >= cfg.max_steps,
                cfg.target_radius,
                cfg.capture_radius,
                cfg.collision_distance,
            )
            if ending is not None:
                outcome, result_a, result_d = ending
                terms_a[result_a] = rewards.terminal_reward(result_a, s)
                terms_d[result_d] = rewards.terminal_reward(result_d, s)
                info_a.update(success=result_a == rewards.WIN, outcome=outcome)
                info_d.update(success=result_d == rewards.WIN, outcome=outcome)
                done = True  # every ending, the timeout included, is a termination
                self.agents = []
        rew = {ATTACKER: sum(terms_a.values()), DEFENDER: sum(terms_d.values())}
        return (
            {ATTACKER: obs_a, DEFENDER: obs_d},
            rew,
            {ATTACKER: done, DEFENDER: done},
            {ATTACKER: False, DEFENDER: False},  # the timeout terminates: see resolve_outcome
            {ATTACKER: info_a, DEFENDER: info_d},
        )


def _spawn(area: tuple, side: float, mirror: float, a: float, b: float) -> tuple[float, float]:
    """A point of a spawn area from four uniform [0, 1) numbers."""
    strip_lo, strip_hi, span = area
    strip = strip_lo if side < 0.5 else strip_hi
    p = strip[0] + (strip[1] - strip[0]) * a
    q = span[0] + (span[1] - span[0]) * b
    return (q, p) if mirror < 0.5 else (p, q)
