"""The Courier directory (thesis §9.2.2): the people a visitor may ask for and their office poses, the
reception's ready pose and the dock poses, on one office map (``data/courier/directory.json``).

:func:`parse_directory` is pure (a document and a cell classifier in, a :class:`Directory` out, or a
:class:`DirectoryError` naming the entry and the field); :func:`load_directory` reads the file and the map.

>>> doc = {"map_id": "m", "reception": {"ready": {"x_m": 0, "y_m": 0, "theta_rad": 0}},
...        "docks": [{"id": "d1", "pose": {"x_m": 1, "y_m": 0, "theta_rad": 0}}],
...        "people": [{"id": "p1", "name": "Ada", "office": "1.01", "pose": {"x_m": 5, "y_m": 5}}]}
>>> d = parse_directory(doc, lambda x, y: "free")
>>> d.person("p1").name, d.docks[0].pre_dock
('Ada', (1.8, 0.0, 0.0))
>>> parse_directory({**doc, "people": []}, lambda x, y: "free")   # degenerate: nobody to visit
Traceback (most recent call last):
...
app.coordinator.courier.directory.DirectoryError: directory: people: must list at least one person
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.coordinator.courier.machine import Pose

__all__ = ["Directory", "DirectoryError", "Dock", "Person", "dock_for", "load_directory", "parse_directory"]

_ID = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")


class DirectoryError(ValueError):
    """A directory file that cannot be used: ``where`` names the entry and field (``people[2].pose.x_m``)."""

    def __init__(self, where: str, reason: str, source: str = "directory") -> None:
        self.where, self.reason = where, reason
        super().__init__(f"{source}: {where}: {reason}")


@dataclass(frozen=True)
class Person:
    """Someone a visitor may ask for, with the pose the robot stops at in front of their office."""

    person_id: str
    name: str
    office: str
    pose: Pose

    def public(self) -> dict[str, Any]:
        x, y, t = self.pose
        return {"id": self.person_id, "name": self.name, "office": self.office,
                "pose": {"x_m": x, "y_m": y, "theta_rad": t}}


@dataclass(frozen=True)
class Dock:
    """A dock: ``pose`` is the robot's pose when docked (facing away from the station); ``pre_dock`` the pose
    ``approach_offset_m`` in front of it, where the navigator brings the robot before the on-board docking
    (:mod:`agents.ground_robot.docking`) backs it in. ``robot_id``: the robot it belongs to, if one."""

    dock_id: str
    pose: Pose
    pre_dock: Pose
    robot_id: str | None = None


@dataclass(frozen=True)
class Directory:
    """The whole directory."""

    map_id: str
    ready: Pose
    docks: tuple[Dock, ...]
    people: tuple[Person, ...]

    def person(self, person_id: str) -> Person | None:
        for p in self.people:
            if p.person_id == person_id:
                return p
        return None

    def dock(self, dock_id: str) -> Dock | None:
        for d in self.docks:
            if d.dock_id == dock_id:
                return d
        return None

    def public(self) -> dict[str, Any]:
        return {"map_id": self.map_id, "reception": {"ready": _pose_public(self.ready)},
                "docks": [{"id": d.dock_id, "pose": _pose_public(d.pose), "robot_id": d.robot_id}
                          for d in self.docks],
                "people": [p.public() for p in self.people]}


def _pose_public(p: Pose) -> dict[str, float]:
    return {"x_m": p[0], "y_m": p[1], "theta_rad": p[2]}


def dock_for(directory: Directory, robot_id: str, pose: Pose | None, taken: Mapping[str, str]) -> Dock:
    """The dock of a robot: the one naming it, else the nearest free one (``taken``: dock id -> robot id),
    else the nearest."""
    for d in directory.docks:
        if d.robot_id == robot_id:
            return d
    free = [d for d in directory.docks if d.robot_id is None and taken.get(d.dock_id) in (None, robot_id)]
    pool = free or list(directory.docks)
    if pose is None:
        return pool[0]
    return min(pool, key=lambda d: (math.hypot(d.pose[0] - pose[0], d.pose[1] - pose[1]), d.dock_id))


def _num(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(float(v)):
        raise DirectoryError(where, "must be a finite number")
    return float(v)


def _pose(v: Any, where: str, classify: Callable[[float, float], str], map_id: str) -> Pose:
    if not isinstance(v, Mapping):
        raise DirectoryError(where, "must be an object {x_m, y_m, theta_rad}")
    x, y = _num(v.get("x_m"), f"{where}.x_m"), _num(v.get("y_m"), f"{where}.y_m")
    t = _num(v.get("theta_rad", 0.0), f"{where}.theta_rad")
    cls = classify(x, y)
    if cls == "outside":
        raise DirectoryError(where, f"({x:g}, {y:g}) m is outside map '{map_id}'")
    if cls != "free":
        raise DirectoryError(where, f"({x:g}, {y:g}) m is an {cls} cell of map '{map_id}', not a free one")
    return x, y, math.remainder(t, 2 * math.pi)


def _text(v: Any, where: str, *, ident: bool = False) -> str:
    if not isinstance(v, str) or not v.strip() or len(v) > 120:
        raise DirectoryError(where, "must be a non-empty string of at most 120 characters")
    if ident and not _ID.match(v):
        raise DirectoryError(where, "must be 1-64 letters, digits, '_', '.' or '-'")
    return v.strip()


def parse_directory(doc: Any, classify: Callable[[float, float], str], source: str = "directory"
                    ) -> Directory:
    """Check a directory document against its map (``classify(x_m, y_m)`` -> ``free | occupied | unknown |
    outside``, as :meth:`app.navigator.robots.maps.RobotMap.classify`); :class:`DirectoryError` names the
    first bad entry."""
    try:
        if not isinstance(doc, Mapping):
            raise DirectoryError("(document)", "must be a JSON object")
        map_id = _text(doc.get("map_id"), "map_id")
        reception = doc.get("reception")
        if not isinstance(reception, Mapping):
            raise DirectoryError("reception", "must be an object with a 'ready' pose")
        ready = _pose(reception.get("ready"), "reception.ready", classify, map_id)
        offset = _num(doc.get("approach_offset_m", 0.8), "approach_offset_m")
        if not 0.0 < offset <= 3.0:
            raise DirectoryError("approach_offset_m", "must be in (0, 3] m")
        docks_doc = doc.get("docks")
        if not isinstance(docks_doc, list) or not docks_doc:
            raise DirectoryError("docks", "must list at least one dock")
        docks: list[Dock] = []
        for i, d in enumerate(docks_doc):
            w = f"docks[{i}]"
            if not isinstance(d, Mapping):
                raise DirectoryError(w, "must be an object {id, pose}")
            did = _text(d.get("id"), f"{w}.id", ident=True)
            if any(x.dock_id == did for x in docks):
                raise DirectoryError(f"{w}.id", f"dock id '{did}' is repeated")
            pose = _pose(d.get("pose"), f"{w}.pose", classify, map_id)
            pre = (pose[0] + offset * math.cos(pose[2]), pose[1] + offset * math.sin(pose[2]), pose[2])
            pre = (round(pre[0], 6), round(pre[1], 6), pre[2])
            if classify(pre[0], pre[1]) != "free":
                raise DirectoryError(f"{w}.pose", f"the pre-dock pose ({pre[0]:g}, {pre[1]:g}) m, "
                                     f"{offset:g} m in front of the dock, is not a free cell of map "
                                     f"'{map_id}'")
            rid = d.get("robot_id")
            owner = None if rid is None else _text(rid, f"{w}.robot_id", ident=True)
            docks.append(Dock(did, pose, pre, owner))
        people_doc = doc.get("people")
        if not isinstance(people_doc, list) or not people_doc:
            raise DirectoryError("people", "must list at least one person")
        people: list[Person] = []
        for i, p in enumerate(people_doc):
            w = f"people[{i}]"
            if not isinstance(p, Mapping):
                raise DirectoryError(w, "must be an object {id, name, office, pose}")
            pid = _text(p.get("id"), f"{w}.id", ident=True)
            if any(x.person_id == pid for x in people):
                raise DirectoryError(f"{w}.id", f"person id '{pid}' is repeated")
            people.append(Person(pid, _text(p.get("name"), f"{w}.name"), _text(p.get("office", "-"),
                                                                              f"{w}.office"),
                                 _pose(p.get("pose"), f"{w}.pose", classify, map_id)))
        return Directory(map_id, ready, tuple(docks), tuple(people))
    except DirectoryError as exc:
        raise DirectoryError(exc.where, exc.reason, source) from None


def load_directory(path: Path, maps_dir: Path) -> Directory:
    """Read and check a directory file against its map under ``maps_dir``; :class:`DirectoryError` if the
    file, its JSON, its map or an entry is bad."""
    from app.navigator.robots.maps import MapError, load_map

    src = str(path)
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise DirectoryError("(file)", f"cannot be read: {exc.strerror or exc}", src) from None
    except json.JSONDecodeError as exc:
        raise DirectoryError("(file)", f"is not valid JSON: {exc.msg} at line {exc.lineno}", src) from None
    map_id = doc.get("map_id") if isinstance(doc, Mapping) else None
    if not isinstance(map_id, str) or not map_id:
        raise DirectoryError("map_id", "must name the office map (a folder of the maps directory)", src)
    try:
        m = load_map(maps_dir, map_id)
    except (MapError, OSError) as exc:
        raise DirectoryError("map_id", f"map '{map_id}' cannot be loaded: {exc}", src) from None
    return parse_directory(doc, m.classify, src)
