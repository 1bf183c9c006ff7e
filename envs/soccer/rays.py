"""Ray observations of the soccer players (the ML-Agents ``RayPerception3D`` layout).

Each player casts 14 rays: 7 angles at 2 heights. The angles are the ML-Agents list
``{0, 45, 90, 135, 180, 110, 70}`` in ML-Agents' own polar convention, measured
counter-clockwise from the player's right-hand side: 90 is straight ahead, 0 is right,
180 is left, 70/110 are 20 degrees either side of ahead and 45/135 are the forward
diagonals. So the rays fan over the front half-circle, symmetric about the heading;
the set is not mirrored to the back (a player does not see behind itself, as in
ML-Agents). As offsets from the heading (positive = to the left) they are
``{-90, -45, 0, +45, +90, +20, -20}`` degrees.

The low rays run at the height of the ball's centre and see everything; the high rays
pass over the ball and see walls, goals and players. Every geom but the ball is an
upright box spanning both heights, so a high ray hits what its low ray hits unless that
was the ball: ``RaySensor`` casts the 7 low rays with one ``mj_multiRay`` call per
player and recasts (``mj_ray``, from the high point) only the rays that hit the ball.
``tests/envs/test_soccer_rays.py`` checks this against casting all 14 rays.

Observation layout (112 float32): ray ``r = height * 7 + angle_index`` owns
``obs[8 r : 8 r + 8]`` = one-hot of the tag it hit (``TAGS``), a no-hit flag and the hit
distance over the ray length (1.0 on no hit). Distances run from the player's centre.
"""

from __future__ import annotations

import mujoco
import numpy as np

RAY_ANGLES_DEG = (0.0, 45.0, 90.0, 135.0, 180.0, 110.0, 70.0)
"""ML-Agents ray angles: counter-clockwise from the player's right, 90 = ahead."""
RAY_OFFSETS = np.deg2rad(np.asarray(RAY_ANGLES_DEG) - 90.0)
"""The same rays as yaw offsets from the heading (radians, positive = left)."""
RAY_HEIGHTS = (0.35, 0.8)
"""Ray heights above the floor: the ball's centre, and above the ball (top at 0.7)."""
FORWARD_RAY = RAY_ANGLES_DEG.index(90.0)
"""Index (within a height) of the ray straight ahead."""

TAGS = ("ball", "own_goal", "opponent_goal", "wall", "teammate", "opponent")
BALL, OWN_GOAL, OPPONENT_GOAL, WALL, TEAMMATE, OPPONENT = range(len(TAGS))
NO_HIT = len(TAGS)
"""Index of the no-hit flag within a ray's 8 values."""
DISTANCE = NO_HIT + 1
"""Index of the distance / ray length within a ray's 8 values."""
RAY_WIDTH = len(TAGS) + 2
N_ANGLES = len(RAY_ANGLES_DEG)
N_HEIGHTS = len(RAY_HEIGHTS)
N_RAYS = N_ANGLES * N_HEIGHTS
OBS_SIZE = N_RAYS * RAY_WIDTH

# Geom groups the rays see (soccer.xml: 0 walls and goals, 1 players, 2 ball).
RAY_GEOMGROUP = np.array([1, 1, 1, 0, 0, 0], dtype=np.uint8)


def ray_slice(height: int, angle_index: int) -> slice:
    """The 8 observation values of one ray."""
    r = height * N_ANGLES + angle_index
    return slice(r * RAY_WIDTH, (r + 1) * RAY_WIDTH)


class RaySensor:
    """Casts every player's rays and encodes the 112-float observations.

    ``tag_tables[team]`` maps ``geom id + 1`` to a tag index (``NO_HIT`` for geom -1,
    i.e. nothing hit); a table per team makes "own goal" the observer's own goal. All
    buffers are allocated once; ``observe`` allocates only the array it returns.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        body_ids: np.ndarray,
        yaw_qpos: np.ndarray,
        teams: np.ndarray,
        tag_tables: np.ndarray,
        ball_geom: int,
        ray_length: float,
    ) -> None:
        n = len(body_ids)
        self._model = model
        self._n = n
        self._body_ids = np.asarray(body_ids, dtype=np.intp)
        self._yaw_qpos = np.asarray(yaw_qpos, dtype=np.intp)
        self._ball_geom = int(ball_geom)
        self._length = float(ray_length)
        # One-hot rows (6 tags + no-hit flag) per team and geom id + 1: (teams, ngeom + 1, 7).
        self._onehot = np.eye(NO_HIT + 1, dtype=np.float32)[tag_tables]
        self._teams = np.asarray(teams, dtype=np.intp)[:, None, None]
        self._pnt = np.zeros((n, N_HEIGHTS, 3))
        self._pnt[:, :, 2] = RAY_HEIGHTS
        self._vec = np.zeros((n, N_ANGLES, 3))
        self._cos = self._vec[:, :, 0]
        self._sin = self._vec[:, :, 1]
        self._angles = np.zeros((n, N_ANGLES))
        self._geomid = np.full((n, N_HEIGHTS, N_ANGLES), -1, dtype=np.int32)
        self._dist = np.zeros((n, N_HEIGHTS, N_ANGLES))
        self._one_geom = np.zeros(1, dtype=np.int32)
        # Argument tuples of the low-ray mj_multiRay calls (views into the buffers).
        self._calls = [
            (
                self._pnt[i, 0],
                self._vec[i].reshape(-1),
                int(self._body_ids[i]),
                self._geomid[i, 0],
                self._dist[i, 0],
            )
            for i in range(n)
        ]

    def observe(self, data: mujoco.MjData) -> np.ndarray:
        """Observations of all players, shape ``(n, OBS_SIZE)`` float32 (a new array).

        Needs the kinematics of ``data`` up to date (``mj_kinematics`` or ``mj_forward``).
        """
        m = self._model
        length = self._length
        np.add(data.qpos[self._yaw_qpos][:, None], RAY_OFFSETS, out=self._angles)
        np.cos(self._angles, out=self._cos)
        np.sin(self._angles, out=self._sin)
        self._pnt[:, :, :2] = data.xpos[self._body_ids, None, :2]
        group = RAY_GEOMGROUP
        multi_ray = mujoco.mj_multiRay
        for pnt, vec, body, geomid, dist in self._calls:
            multi_ray(m, data, pnt, vec, group, True, body, geomid, dist, None, N_ANGLES, length)
        geomid = self._geomid
        dist = self._dist
        geomid[:, 1] = geomid[:, 0]
        dist[:, 1] = dist[:, 0]
        for k in np.flatnonzero(geomid[:, 0] == self._ball_geom):
            i, a = divmod(int(k), N_ANGLES)
            dist[i, 1, a] = mujoco.mj_ray(
                m,
                data,
                self._pnt[i, 1],
                self._vec[i, a],
                group,
                1,
                int(self._body_ids[i]),
                self._one_geom,
            )
            geomid[i, 1, a] = self._one_geom[0]
        # A geom past the cutoff may still be reported: count it as no hit.
        far = dist > length
        if far.any():
            geomid[far] = -1
        out = np.empty((self._n, N_HEIGHTS, N_ANGLES, RAY_WIDTH), dtype=np.float32)
        out[..., :DISTANCE] = self._onehot[self._teams, geomid + 1]
        np.divide(dist, length, out=out[..., DISTANCE])
        out[..., DISTANCE][geomid < 0] = 1.0
        return out.reshape(self._n, OBS_SIZE)


def tag_tables(
    ngeom: int,
    ball: list[int],
    walls: list[int],
    goals: dict[str, list[int]],
    players: dict[str, list[int]],
    teams: tuple[str, ...],
) -> np.ndarray:
    """Per-team geom-id -> tag tables, shape ``(len(teams), ngeom + 1)``, index ``geom + 1``.

    ``goals[team]`` are the geoms of the goal ``team`` defends; ``players[team]`` the
    geoms of that team's players. Any other geom (and geom -1) maps to ``NO_HIT``.
    """
    tables = np.full((len(teams), ngeom + 1), NO_HIT, dtype=np.intp)
    for row, team in enumerate(teams):
        table = tables[row]
        table[np.asarray(ball, dtype=np.intp) + 1] = BALL
        table[np.asarray(walls, dtype=np.intp) + 1] = WALL
        for other in teams:
            own = other == team
            table[np.asarray(goals[other], dtype=np.intp) + 1] = OWN_GOAL if own else OPPONENT_GOAL
            table[np.asarray(players[other], dtype=np.intp) + 1] = TEAMMATE if own else OPPONENT
    return tables
