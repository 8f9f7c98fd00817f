"""Replay of real pedestrian trajectories (ETH / UCY), placed into a map by a rigid transform.

Data (``data/pedestrians``: UCY carried; ETH from a copy of your own)
--------------------------------------------------------------------
* ``ucy/*.txt``, ``eth_ucy/*.txt``: tab-separated ``frame ped_id x y`` in metres; frame step 10 = 0.4 s,
  so one frame is 0.04 s (:data:`ETH_UCY_FRAME_DT_S`). **Not** for ``biwi_eth.txt``, whose true step
  is ~0.667 s: replay ETH from ``ewap_original/seq_eth/obsmat.txt`` instead (:func:`load_pedestrians` refuses
  ``biwi_eth.txt`` unless ``frame_dt_s`` is given explicitly).
* ``*/obsmat.txt`` (EWAP / OpenTraj): ``frame id pos_x pos_z pos_y v_x v_z v_y`` (pos_z, v_z unused);
  ``seq_eth`` has frame step 6 = 0.4 s (1/15 s per frame), ``seq_hotel`` step 10 = 0.4 s, UCY
  ``zara01`` 25 frames per second (step 10 = 0.4 s).

Model
-----
Each person's samples are linearly interpolated in time (internal missing frames too); a person is
present from their first to their last sample (people enter and leave). Data coordinates ``p`` map to
the map frame by ``R(yaw) p + t`` (:class:`RigidTransform2D`); replay time ``t_s`` reads the data at
``t_s + time_offset_s`` (data time 0 = frame 0).

:func:`parse_eth_ucy` and :func:`parse_obsmat` are pure (text in); :func:`load_pedestrians` reads files.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ETH_UCY_FRAME_DT_S",
    "OBSMAT_FRAME_DT_S",
    "PedestrianDataError",
    "PedestrianReplay",
    "PedestrianTracks",
    "PeopleState",
    "RigidTransform2D",
    "load_pedestrians",
    "parse_eth_ucy",
    "parse_obsmat",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

ETH_UCY_FRAME_DT_S = 0.4 / 10
OBSMAT_FRAME_DT_S = {"seq_eth": 0.4 / 6, "seq_hotel": 0.4 / 10, "zara01": 1.0 / 25}


class PedestrianDataError(ValueError):
    """A trajectory file is malformed or must not be replayed as asked."""


@dataclass(frozen=True, eq=False)
class PedestrianTracks:
    """Raw samples: ``frame[k]``, ``ped_id[k]``, ``xy_m[k]`` (data frame), and seconds per frame."""

    frame: IntArray
    ped_id: IntArray
    xy_m: FloatArray
    frame_dt_s: float
    name: str = ""

    def __post_init__(self) -> None:
        n = len(self.frame)
        if len(self.ped_id) != n or self.xy_m.shape != (n, 2):
            raise PedestrianDataError("frame, ped_id and xy_m must have matching lengths")
        if not self.frame_dt_s > 0.0:
            raise PedestrianDataError(f"frame_dt_s must be > 0, got {self.frame_dt_s}")

    @property
    def ids(self) -> IntArray:
        """Sorted unique person ids."""
        out: IntArray = np.unique(self.ped_id)
        return out


def _rows(text: str, min_cols: int) -> FloatArray:
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        return np.zeros((0, min_cols))
    try:
        a = np.array([[float(v) for v in ln.split()] for ln in lines], dtype=float)
    except ValueError as exc:
        raise PedestrianDataError(f"non-numeric trajectory row: {exc}") from exc
    if a.ndim != 2 or a.shape[1] < min_cols:
        raise PedestrianDataError(f"expected >= {min_cols} columns per row")
    return a


def parse_eth_ucy(text: str, frame_dt_s: float = ETH_UCY_FRAME_DT_S, name: str = "") -> PedestrianTracks:
    """Parse the ``frame ped_id x y`` format (Trajectron++ / Social-GAN copies of ETH/UCY).

    Examples
    --------
    >>> t = parse_eth_ucy("0\\t1\\t1.0\\t2.0\\n10\\t1\\t1.5\\t2.0\\n")
    >>> t.frame.tolist(), t.ids.tolist(), t.xy_m[1].tolist()
    ([0, 10], [1], [1.5, 2.0])
    >>> parse_eth_ucy("").frame.size
    0
    """
    a = _rows(text, 4)
    return PedestrianTracks(np.rint(a[:, 0]).astype(np.int64), np.rint(a[:, 1]).astype(np.int64),
                            a[:, 2:4].copy(), frame_dt_s, name)


def parse_obsmat(text: str, frame_dt_s: float, name: str = "") -> PedestrianTracks:
    """Parse an EWAP ``obsmat.txt`` (``frame id pos_x pos_z pos_y v_x v_z v_y``): x = pos_x, y = pos_y."""
    a = _rows(text, 5)
    return PedestrianTracks(np.rint(a[:, 0]).astype(np.int64), np.rint(a[:, 1]).astype(np.int64),
                            a[:, [2, 4]].copy(), frame_dt_s, name)


def load_pedestrians(path: str | Path, frame_dt_s: float | None = None) -> PedestrianTracks:
    """Read a trajectory file: ``obsmat.txt`` (EWAP) or an ``eth_ucy/*.txt`` file.

    Raises
    ------
    PedestrianDataError
        For ``biwi_eth.txt`` without an explicit ``frame_dt_s`` (its 0.4 s step is wrong), or an
        ``obsmat.txt`` of an unknown sequence without ``frame_dt_s``.
    """
    p = Path(path)
    text = p.read_text()
    if p.name == "obsmat.txt":
        dt = frame_dt_s if frame_dt_s is not None else OBSMAT_FRAME_DT_S.get(p.parent.name)
        if dt is None:
            raise PedestrianDataError(f"unknown frame period for {p}: pass frame_dt_s")
        return parse_obsmat(text, dt, name=p.parent.name)
    if p.name == "biwi_eth.txt" and frame_dt_s is None:
        raise PedestrianDataError("biwi_eth.txt has a wrong time step (~0.667 s, not 0.4 s): replay "
                                  "ewap_original/seq_eth/obsmat.txt instead, or pass frame_dt_s")
    return parse_eth_ucy(text, ETH_UCY_FRAME_DT_S if frame_dt_s is None else frame_dt_s, name=p.stem)


@dataclass(frozen=True)
class RigidTransform2D:
    """Data frame -> map frame: ``p_map = R(yaw_rad) p_data + (tx_m, ty_m)``."""

    yaw_rad: float = 0.0
    tx_m: float = 0.0
    ty_m: float = 0.0

    @staticmethod
    def placing(data_point_m: tuple[float, float], map_point_m: tuple[float, float],
                yaw_rad: float = 0.0) -> RigidTransform2D:
        """The transform rotating by ``yaw_rad`` that sends ``data_point_m`` onto ``map_point_m``."""
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        dx, dy = data_point_m
        return RigidTransform2D(yaw_rad, map_point_m[0] - (c * dx - s * dy),
                                map_point_m[1] - (s * dx + c * dy))

    def apply(self, xy_m: FloatArray) -> FloatArray:
        """Transform points ``(N, 2)``."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        p = np.asarray(xy_m, dtype=float).reshape(-1, 2)
        return np.stack([c * p[:, 0] - s * p[:, 1] + self.tx_m,
                         s * p[:, 0] + c * p[:, 1] + self.ty_m], axis=1)

    def rotate(self, v: FloatArray) -> FloatArray:
        """Rotate vectors ``(N, 2)`` (velocities)."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        q = np.asarray(v, dtype=float).reshape(-1, 2)
        return np.stack([c * q[:, 0] - s * q[:, 1], s * q[:, 0] + c * q[:, 1]], axis=1)


@dataclass(frozen=True, eq=False)
class PeopleState:
    """People present at one instant, map frame: ids, positions ``(N, 2)`` m, velocities ``(N, 2)`` m/s."""

    ids: IntArray
    xy_m: FloatArray
    vel_mps: FloatArray
    radius_m: FloatArray

    @staticmethod
    def empty() -> PeopleState:
        """No one."""
        return PeopleState(np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))


class PedestrianReplay:
    """Replay tracks in the map frame with linear interpolation in time.

    Parameters
    ----------
    tracks : PedestrianTracks
        The data.
    transform : RigidTransform2D
        Data frame -> map frame.
    time_offset_s : float
        Replay time ``t_s`` reads data time ``t_s + time_offset_s`` (data time = frame * frame_dt_s).
    radius_m : float
        Body radius given to every person.

    Examples
    --------
    >>> tr = parse_eth_ucy("0 1 0.0 0.0\\n10 1 0.4 0.0\\n10 2 5.0 5.0\\n")
    >>> rep = PedestrianReplay(tr, RigidTransform2D(math.pi / 2, 1.0, 0.0))
    >>> s = rep.state_at(0.2)             # half-way between frames 0 and 10 (0.4 s apart)
    >>> s.ids.tolist(), np.round(s.xy_m, 6).tolist(), np.round(s.vel_mps, 6).tolist()
    ([1], [[1.0, 0.2]], [[0.0, 1.0]])
    >>> rep.state_at(-1.0).ids.size      # before anyone appears
    0
    """

    def __init__(self, tracks: PedestrianTracks, transform: RigidTransform2D = RigidTransform2D(),
                 time_offset_s: float = 0.0, radius_m: float = 0.25) -> None:
        self.tracks = tracks
        self.transform = transform
        self.time_offset_s = float(time_offset_s)
        self.radius_m = float(radius_m)
        ids = tracks.ids
        self._ids = ids
        # time axis: the distinct frames of the data (non-uniform in ETH's obsmat); positions are
        # interpolated onto it per person, between that person's first and last sample
        frames = np.unique(tracks.frame).astype(float)
        if frames.size == 0:
            frames = np.zeros(1)
        pos = np.full((frames.size, ids.size, 2), np.nan)
        col = np.searchsorted(ids, tracks.ped_id)
        first = np.zeros(ids.size)
        last = np.zeros(ids.size)
        xy_map = transform.apply(tracks.xy_m)
        for j in range(ids.size):
            sel = col == j
            fr, uniq = np.unique(tracks.frame[sel].astype(float), return_index=True)
            pts = xy_map[sel][uniq]
            first[j], last[j] = fr[0], fr[-1]
            lo, hi = np.searchsorted(frames, [fr[0], fr[-1]])
            span = frames[lo : hi + 1]
            pos[lo : hi + 1, j, 0] = np.interp(span, fr, pts[:, 0])
            pos[lo : hi + 1, j, 1] = np.interp(span, fr, pts[:, 1])
        self._frames = frames
        self._pos = pos
        self._first = first
        self._last = last

    @property
    def time_span_s(self) -> tuple[float, float]:
        """Replay times of the first and last sample."""
        dt = self.tracks.frame_dt_s
        return (float(self._frames[0]) * dt - self.time_offset_s,
                float(self._frames[-1]) * dt - self.time_offset_s)

    def state_at(self, t_s: float) -> PeopleState:
        """People present at replay time ``t_s`` (map frame), velocities from the bracketing samples."""
        if self._ids.size == 0:
            return PeopleState.empty()
        dt = self.tracks.frame_dt_s
        u = (t_s + self.time_offset_s) / dt  # fractional data frame
        fr = self._frames
        present = (self._first <= u) & (self._last >= u)
        if not present.any():
            return PeopleState.empty()
        n = fr.size
        k = int(np.searchsorted(fr, u, side="right")) - 1  # fr[k] <= u < fr[k + 1]
        k = min(max(k, 0), n - 1)
        k1 = min(k + 1, n - 1)
        a = self._pos[k, present]
        b = self._pos[k1, present]
        if k1 == k or u == fr[k]:
            xy = a.copy()
            # velocity from the interval ahead, or behind at a person's last sample
            ahead = (self._last[present] > fr[k]) & (k1 > k)
            k0 = max(k - 1, 0)
            prev = self._pos[k0, present]
            with np.errstate(invalid="ignore", divide="ignore"):
                v_ahead = (b - a) / ((fr[k1] - fr[k]) * dt)
                v_back = (a - prev) / ((fr[k] - fr[k0]) * dt)
            vel = np.where(ahead[:, None], v_ahead, v_back)
            vel = np.where(np.isfinite(vel), vel, 0.0)
        else:
            w = (u - fr[k]) / (fr[k1] - fr[k])
            xy = a + w * (b - a)
            vel = (b - a) / ((fr[k1] - fr[k]) * dt)
        return PeopleState(self._ids[present].copy(), xy, vel, np.full(int(present.sum()), self.radius_m))
