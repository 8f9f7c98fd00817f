"""Social-force pedestrians (Helbing & Molnár 1995) that react to each other, walls and the robot.

Model (Helbing D., Molnár P., "Social force model for pedestrian dynamics", Phys. Rev. E 51, 1995)
-------------------------------------------------------------------------------------------------
For pedestrian ``a`` at ``r_a`` with velocity ``v_a``, desired speed ``v0_a`` and goal direction ``e_a``:

* driving force ``(v0_a e_a - v_a) / tau``                                    (HM eq. 2)
* repulsion from pedestrian ``b``: ``-grad_r V(b_ab)``, ``V(b) = V0 exp(-b / sigma)`` with the elliptic
  semi-minor axis ``2 b = sqrt((|r| + |r - s e_b|)^2 - s^2)``, ``r = r_a - r_b``, ``s = |v_b| dt_pred``
  (HM eqs. 3-4)
* repulsion from walls: ``-grad U(d)``, ``U(d) = U0 exp(-d / R)``, ``d`` the distance to the nearest
  occupied cell of the grid                                                    (HM eq. 5)
* field of view: forces from behind (outside ``2 phi``) are weighted by ``c``  (HM eq. 7)
* speed capped at ``v_max_factor * v0``                                        (HM eqs. 10-11)
* optional fluctuation ``noise_std_mps2 * N(0, 1)`` per axis (HM's fluctuation term), from ``rng``.
* arrival (addition): within ``v0 tau`` of its goal a person's desired speed is ``dist / tau``, so it
  settles on the goal; ``arrived`` latches once it comes within ``goal_tolerance_m``.

Deviation, stated: distances in ``V`` and ``U`` are measured between body *surfaces* (``b`` minus the two
radii, ``d`` minus the radius), as in Helbing, Farkas & Vicsek (2000) where interactions act on
``r_ab - (r_a + r_b)``; and a body contact force ``k_body * overlap`` (their eq. 3, ``k / m``) pushes
apart overlapping bodies. With HM's point-like potential and V0 = 2.1 m²/s² a head-on pair balances at
~0.3 m centre distance, i.e. 0.25 m bodies would interpenetrate.

The robot is one more (non-reactive) agent with its own position and velocity; whether people react to
it is ``sees_robot`` (CrowdNav's "invisible robot" setting is ``sees_robot=False``).

:func:`social_forces` is vectorised; :func:`social_forces_reference` is the plain per-pair loop kept as
the test oracle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sim.robot.maps import OccupancyGrid
from sim.robot.people import PeopleState

__all__ = [
    "ShuttleCrowd",
    "SocialForceCrowd",
    "SocialForceParams",
    "WallField",
    "circle_crossing",
    "social_forces",
    "social_forces_reference",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class SocialForceParams:
    """Parameters; defaults are Helbing & Molnár's (tau 0.5 s, V0 2.1 m²/s², sigma 0.3 m, U0 10, R 0.2)."""

    tau_s: float = 0.5
    v0_mps: float = 1.34
    v_max_factor: float = 1.3
    V0_m2ps2: float = 2.1
    sigma_m: float = 0.3
    dt_pred_s: float = 2.0
    U0_m2ps2: float = 10.0
    R_m: float = 0.2
    phi_rad: float = math.radians(100.0)
    c_outside: float = 0.5
    radius_m: float = 0.25
    k_body_ps2: float = 1500.0  # Helbing-Farkas-Vicsek k / m = 1.2e5 / 80 kg
    robot_v0_m2ps2: float = 2.1
    robot_sigma_m: float = 0.3
    noise_std_mps2: float = 0.0
    goal_tolerance_m: float = 0.3
    max_substep_s: float = 0.05


class WallField:
    """Distance and direction to the nearest occupied cell of a grid (precomputed EDT with indices).

    ``query(xy)`` returns ``(distance_m, unit_vector_away_from_wall)`` for points ``(N, 2)``; the distance is
    from the point to the nearest occupied cell *centre* minus half a cell (approximately to its edge).
    Points off the grid use the nearest on-grid cell's answer plus the offset.
    """

    def __init__(self, grid: OccupancyGrid) -> None:
        from scipy.ndimage import distance_transform_edt

        self.grid = grid
        self._has = bool(grid.occupied.any())
        if self._has:
            _, idx = distance_transform_edt(~grid.occupied, return_indices=True)
            self._near_row = idx[0]
            self._near_col = idx[1]

    def query(self, xy_m: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Distances ``(N,)`` and away-from-wall unit vectors ``(N, 2)``; ``inf`` and zeros without walls."""
        p = np.asarray(xy_m, dtype=float).reshape(-1, 2)
        n = p.shape[0]
        if not self._has or n == 0:
            return np.full(n, np.inf), np.zeros((n, 2))
        g = self.grid
        row, col = g.world_to_cell(p[:, 0], p[:, 1])
        row = np.clip(row, 0, g.shape[0] - 1)
        col = np.clip(col, 0, g.shape[1] - 1)
        wr = self._near_row[row, col]
        wc = self._near_col[row, col]
        wx, wy = g.cell_to_world(wr, wc)
        diff = p - np.stack([wx, wy], axis=1)
        dist = np.hypot(diff[:, 0], diff[:, 1])
        with np.errstate(invalid="ignore", divide="ignore"):
            e = np.where(dist[:, None] > 1e-9, diff / dist[:, None], 0.0)
        return np.maximum(dist - 0.5 * g.resolution_m, 0.0), e


def _fov_weight(desired_dir: FloatArray, force: FloatArray, phi_rad: float, c_out: float) -> FloatArray:
    """HM eq. 7: weight 1 if the source is within +-phi of the walking direction, else c."""
    # the source lies opposite to the repulsive force: in view iff e . (-f) >= |f| cos(phi)
    fn = np.linalg.norm(force, axis=-1)
    dot = -np.sum(desired_dir * force, axis=-1)
    return np.where(dot >= fn * math.cos(phi_rad), 1.0, c_out)


def _ellipse_force(r: FloatArray, v_other: FloatArray, p: SocialForceParams, V0: float, sigma: float,
                   radii_sum: FloatArray) -> FloatArray:
    """-grad_r V(b(r)) for relative positions r (..., 2) of the subject from the other (HM eqs. 3-4)."""
    s = np.linalg.norm(v_other, axis=-1) * p.dt_pred_s
    with np.errstate(invalid="ignore", divide="ignore"):
        e = np.where(s[..., None] > 1e-12, v_other * p.dt_pred_s / s[..., None], 0.0)
    r2 = r - s[..., None] * e
    nr = np.maximum(np.linalg.norm(r, axis=-1), 1e-9)
    nr2 = np.maximum(np.linalg.norm(r2, axis=-1), 1e-9)
    b = 0.5 * np.sqrt(np.maximum((nr + nr2) ** 2 - s * s, 1e-18))
    b = np.maximum(b, 1e-9)
    db_dr = ((nr + nr2) / (4.0 * b))[..., None] * (r / nr[..., None] + r2 / nr2[..., None])  # (HM 4)
    gap = np.maximum(b - radii_sum, 0.0)
    mag = (V0 / sigma) * np.exp(-gap / sigma)
    out: FloatArray = mag[..., None] * db_dr
    return out


def social_forces(pos: FloatArray, vel: FloatArray, goal_dir: FloatArray, v0: FloatArray, radii: FloatArray,
                  params: SocialForceParams, wall_dist_m: FloatArray | None = None,
                  wall_dir: FloatArray | None = None, robot_xy: FloatArray | None = None,
                  robot_vel: FloatArray | None = None, robot_radius_m: float = 0.3) -> FloatArray:
    """Total social force (acceleration, m/s²) on each of N pedestrians, vectorised over pairs.

    Parameters
    ----------
    pos, vel : ndarray (N, 2)
        Positions (m) and velocities (m/s), map frame.
    goal_dir : ndarray (N, 2)
        Unit vectors toward each goal (zero to stand still).
    v0 : ndarray (N,)
        Desired speeds.
    radii : ndarray (N,)
        Body radii.
    wall_dist_m, wall_dir : ndarray (N,), (N, 2), optional
        Distance to the nearest wall and the unit vector pointing away from it.
    robot_xy, robot_vel : ndarray (2,), optional
        The robot, if people see it.

    Examples
    --------
    >>> f = social_forces(np.zeros((1, 2)), np.zeros((1, 2)), np.array([[1.0, 0.0]]), np.array([1.0]),
    ...                   np.array([0.25]), SocialForceParams(tau_s=0.5))
    >>> f.tolist()     # alone, at rest: (v0 e - v) / tau
    [[2.0, 0.0]]
    >>> social_forces(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0),
    ...               SocialForceParams()).shape
    (0, 2)
    """
    p = params
    n = pos.shape[0]
    f = (v0[:, None] * goal_dir - vel) / p.tau_s  # (HM 2)
    if n == 0:
        return f
    walk_dir = goal_dir
    if n > 1:
        r = pos[:, None, :] - pos[None, :, :]  # (N, N, 2) from b to a
        rs = radii[:, None] + radii[None, :]
        fab = _ellipse_force(r, np.broadcast_to(vel[None, :, :], r.shape), p, p.V0_m2ps2, p.sigma_m, rs)
        w = _fov_weight(walk_dir[:, None, :], fab, p.phi_rad, p.c_outside)
        fab = fab * w[..., None]
        # body contact (Helbing-Farkas-Vicsek): k (r_a + r_b - d) n
        d = np.linalg.norm(r, axis=-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            nvec = np.where(d[..., None] > 1e-9, r / d[..., None], 0.0)
        overlap = np.maximum(rs - d, 0.0)
        fab = fab + p.k_body_ps2 * overlap[..., None] * nvec
        idx = np.arange(n)
        fab[idx, idx] = 0.0
        f = f + fab.sum(axis=1)
    if wall_dist_m is not None and wall_dir is not None:
        finite = np.isfinite(wall_dist_m)
        gap = np.where(finite, np.maximum(wall_dist_m - radii, 0.0), np.inf)
        fw = ((p.U0_m2ps2 / p.R_m) * np.exp(-gap / p.R_m))[:, None] * wall_dir  # (HM 5)
        overlap = np.where(finite, np.maximum(radii - wall_dist_m, 0.0), 0.0)
        fw = fw + p.k_body_ps2 * overlap[:, None] * wall_dir
        f = f + np.where(finite[:, None], fw, 0.0)
    if robot_xy is not None:
        rv = np.zeros(2) if robot_vel is None else np.asarray(robot_vel, dtype=float)
        r = pos - np.asarray(robot_xy, dtype=float)[None, :]
        fr = _ellipse_force(r, np.broadcast_to(rv, r.shape), p, p.robot_v0_m2ps2, p.robot_sigma_m,
                            radii + robot_radius_m)
        fr = fr * _fov_weight(walk_dir, fr, p.phi_rad, p.c_outside)[:, None]
        d = np.linalg.norm(r, axis=-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            nvec = np.where(d[:, None] > 1e-9, r / d[:, None], 0.0)
        fr = fr + p.k_body_ps2 * np.maximum(radii + robot_radius_m - d, 0.0)[:, None] * nvec
        f = f + fr
    return f


def social_forces_reference(pos: FloatArray, vel: FloatArray, goal_dir: FloatArray, v0: FloatArray,
                            radii: FloatArray, params: SocialForceParams) -> FloatArray:
    """Plain per-pair loop of the pedestrian part of :func:`social_forces` (no walls, no robot): oracle."""
    p = params
    n = pos.shape[0]
    out = np.zeros((n, 2))
    for a in range(n):
        fa = (v0[a] * goal_dir[a] - vel[a]) / p.tau_s
        for b in range(n):
            if a == b:
                continue
            r = pos[a] - pos[b]
            speed_b = math.hypot(vel[b, 0], vel[b, 1])
            s = speed_b * p.dt_pred_s
            e = vel[b] / speed_b if speed_b > 0 else np.zeros(2)
            r2 = r - s * e
            nr, nr2 = max(math.hypot(*r), 1e-9), max(math.hypot(*r2), 1e-9)
            bb = max(0.5 * math.sqrt(max((nr + nr2) ** 2 - s * s, 1e-18)), 1e-9)
            grad_b = (nr + nr2) / (4 * bb) * (r / nr + r2 / nr2)
            gap = max(bb - radii[a] - radii[b], 0.0)
            force = p.V0_m2ps2 / p.sigma_m * math.exp(-gap / p.sigma_m) * grad_b
            fn = math.hypot(*force)
            in_view = -(goal_dir[a] @ force) >= fn * math.cos(p.phi_rad)
            force = force * (1.0 if in_view else p.c_outside)
            d = math.hypot(*r)
            if d > 1e-9 and d < radii[a] + radii[b]:
                force = force + p.k_body_ps2 * (radii[a] + radii[b] - d) * r / d
            fa = fa + force
        out[a] = fa
    return out


class SocialForceCrowd:
    """A crowd of social-force pedestrians with goals, optionally in a map and reacting to a robot.

    Parameters
    ----------
    positions_m, goals_m : ndarray (N, 2)
        Start positions and goals, map frame.
    params : SocialForceParams
        Model parameters.
    grid : OccupancyGrid, optional
        Walls (occupied cells) to avoid.
    rng : numpy.random.Generator, optional
        For the fluctuation term (``params.noise_std_mps2``); default ``default_rng(0)``.
    sees_robot : bool
        Whether people react to the robot (False = CrowdNav's invisible robot).
    v0_mps : ndarray (N,), optional
        Per-person desired speeds (default ``params.v0_mps``).

    Examples
    --------
    >>> crowd = SocialForceCrowd(np.array([[0.0, 0.0]]), np.array([[2.0, 0.0]]))
    >>> for _ in range(100):
    ...     crowd.step(0.1)
    >>> bool(crowd.arrived[0]), round(float(crowd.positions_m[0, 1]), 6)
    (True, 0.0)
    """

    def __init__(self, positions_m: FloatArray, goals_m: FloatArray,
                 params: SocialForceParams = SocialForceParams(), grid: OccupancyGrid | None = None,
                 rng: np.random.Generator | None = None, sees_robot: bool = True,
                 v0_mps: FloatArray | None = None) -> None:
        self.params = params
        self.pos = np.array(positions_m, dtype=float).reshape(-1, 2)
        self.goals = np.array(goals_m, dtype=float).reshape(-1, 2)
        if self.pos.shape != self.goals.shape:
            raise ValueError("positions_m and goals_m must have the same shape")
        n = self.pos.shape[0]
        self.vel = np.zeros((n, 2))
        self.v0 = np.full(n, params.v0_mps) if v0_mps is None else np.asarray(v0_mps, dtype=float).copy()
        self.radii = np.full(n, params.radius_m)
        self.ids = np.arange(n, dtype=np.int64)
        self.arrived = np.zeros(n, dtype=bool)
        self.sees_robot = sees_robot
        self.walls = WallField(grid) if grid is not None else None
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.time_s = 0.0

    @property
    def positions_m(self) -> FloatArray:
        """Current positions ``(N, 2)`` (a copy)."""
        return self.pos.copy()

    def set_goals(self, goals_m: FloatArray) -> None:
        """Give new goals; arrival flags are reset."""
        self.goals = np.array(goals_m, dtype=float).reshape(self.pos.shape)
        self.arrived[:] = False

    def _goal_dir(self) -> tuple[FloatArray, FloatArray]:
        """Unit directions to the goals and the desired speeds (tapered near the goal)."""
        d = self.goals - self.pos
        dist = np.linalg.norm(d, axis=1)
        self.arrived |= dist < self.params.goal_tolerance_m
        with np.errstate(invalid="ignore", divide="ignore"):
            e = np.where(dist[:, None] > 1e-9, d / dist[:, None], 0.0)
        # arrival: within v0 tau of the goal the desired speed is dist / tau, so people settle on their
        # goal instead of overshooting it by ~v0 tau (an addition to HM, whose goals are far destinations)
        speed = np.minimum(self.v0, dist / self.params.tau_s)
        return e, speed

    def step(self, dt_s: float, robot_xy: FloatArray | None = None, robot_vel: FloatArray | None = None,
             robot_radius_m: float = 0.3) -> None:
        """Advance by ``dt_s`` (split into substeps of at most ``params.max_substep_s``)."""
        if dt_s <= 0.0 or self.pos.shape[0] == 0:
            self.time_s += max(dt_s, 0.0)
            return
        p = self.params
        n_sub = max(1, math.ceil(dt_s / p.max_substep_s - 1e-9))
        h = dt_s / n_sub
        see = self.sees_robot and robot_xy is not None
        for _ in range(n_sub):
            e, v_des = self._goal_dir()
            wd = wdir = None
            if self.walls is not None:
                wd, wdir = self.walls.query(self.pos)
            f = social_forces(self.pos, self.vel, e, v_des, self.radii, p, wd, wdir,
                              robot_xy if see else None, robot_vel if see else None, robot_radius_m)
            if p.noise_std_mps2 > 0.0:
                f = f + p.noise_std_mps2 * self.rng.standard_normal(f.shape)
            v = self.vel + h * f
            speed = np.linalg.norm(v, axis=1)
            vmax = p.v_max_factor * self.v0  # (HM 10-11)
            scale = np.where(speed > vmax, vmax / np.maximum(speed, 1e-12), 1.0)
            self.vel = v * scale[:, None]
            self.pos = self.pos + h * self.vel  # semi-implicit Euler
        self._goal_dir()
        self.time_s += dt_s

    def state(self) -> PeopleState:
        """People as a :class:`~sim.robot.people.PeopleState` (map frame)."""
        return PeopleState(self.ids.copy(), self.pos.copy(), self.vel.copy(), self.radii.copy())


class ShuttleCrowd(SocialForceCrowd):
    """Social-force people who walk back and forth between their start and their goal for as long as the
    simulation runs: a steady flow across a route, where people who stood on their goals for ever would
    become walls. ``trips`` counts the ends each person has reached.

    >>> crowd = ShuttleCrowd(np.array([[0.0, 0.0]]), np.array([[8.0, 0.0]]))
    >>> xs = []
    >>> for _ in range(100):
    ...     crowd.step(0.1)
    ...     xs.append(float(crowd.positions_m[0, 0]))
    >>> int(crowd.trips[0]), max(xs) > 7.8, xs[-1] < 6.5          # there, and on its way back
    (1, True, True)
    """

    def __init__(self, positions_m: FloatArray, goals_m: FloatArray, **kwargs: Any) -> None:
        super().__init__(positions_m, goals_m, **kwargs)
        self._other_end = self.pos.copy()
        self.trips = np.zeros(len(self.pos), dtype=np.int64)

    def step(self, dt_s: float, robot_xy: FloatArray | None = None, robot_vel: FloatArray | None = None,
             robot_radius_m: float = 0.3) -> None:
        """One step of the social-force model; people who arrived turn round."""
        super().step(dt_s, robot_xy, robot_vel, robot_radius_m)
        turn = np.flatnonzero(self.arrived)
        if len(turn):
            goals = self.goals.copy()
            goals[turn], self._other_end[turn] = self._other_end[turn].copy(), self.goals[turn].copy()
            self.trips[turn] += 1
            self.set_goals(goals)


def circle_crossing(n: int, radius_m: float, rng: np.random.Generator,
                    centre_m: tuple[float, float] = (0.0, 0.0), body_radius_m: float = 0.25,
                    jitter_m: float = 0.5, max_tries: int = 10_000) -> tuple[FloatArray, FloatArray]:
    """CrowdNav's circle-crossing scenario: N people on a circle, each walking to the antipode.

    Angles are uniform; each start gets a uniform jitter in ``[-jitter/2, jitter/2]²`` and its goal is the
    antipode of the jittered start (about the centre). Draws are rejected until all starts and all goals
    are at least ``2 * body_radius_m + 0.1`` m apart (Chen et al., CrowdNav
    ``generate_circle_crossing_human``).

    Returns
    -------
    (starts, goals) : ndarray (N, 2) each

    Raises
    ------
    RuntimeError
        If no valid placement is found in ``max_tries`` draws per person.

    Examples
    --------
    >>> s, g = circle_crossing(4, 4.0, np.random.default_rng(0))
    >>> np.allclose(s + g, 0.0), s.shape
    (True, (4, 2))
    >>> circle_crossing(0, 4.0, np.random.default_rng(0))[0].shape
    (0, 2)
    """
    c = np.asarray(centre_m, dtype=float)
    starts: list[FloatArray] = []
    goals: list[FloatArray] = []
    min_d = 2.0 * body_radius_m + 0.1
    for _ in range(n):
        for _try in range(max_tries):
            ang = rng.uniform(0.0, 2.0 * math.pi)
            off = rng.uniform(-0.5, 0.5, size=2) * jitter_m
            s = np.array([radius_m * math.cos(ang), radius_m * math.sin(ang)]) + off
            g = -s
            if all(np.linalg.norm(s - q) >= min_d for q in starts) and \
                    all(np.linalg.norm(g - q) >= min_d for q in goals):
                starts.append(s)
                goals.append(g)
                break
        else:
            raise RuntimeError(f"circle_crossing: cannot place {n} people on a {radius_m} m circle")
    if not starts:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.array(starts) + c, np.array(goals) + c
