"""The museum's catalogue (thesis §9.3.1): the predefined stops of the tour and the multimedia items the
guide can put on the wide screen. Pure: :func:`parse_catalogue` takes the decoded JSON of
``data/virgil/stops.json``.

Poses are in the robot map's frame (x east/right, y north/up, metres; theta CCW from +x, radians).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

from app.coordinator.virgil.exceptions import CatalogueInvalid, UnknownMedia, UnknownStop

__all__ = ["Catalogue", "MediaItem", "Stop", "parse_catalogue"]

_ID = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")
_FILE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,127}$")
MEDIA_KINDS = ("image", "text", "video", "web")


@dataclass(frozen=True)
class MediaItem:
    """A multimedia item: a local file of the media folder (``file``) or an outside ``url``."""

    media_id: str
    title: str
    kind: str
    file: str | None = None
    url: str | None = None
    credit: str = ""


@dataclass(frozen=True)
class Stop:
    """A stop of the tour: where the robot stands (map frame) and the items that go with it."""

    stop_id: str
    name: str
    x_m: float
    y_m: float
    theta_rad: float
    description: str = ""
    media_ids: tuple[str, ...] = ()


@dataclass(frozen=True)
class Catalogue:
    """The stops and media of one museum map."""

    map_id: str
    stops: tuple[Stop, ...]
    media: tuple[MediaItem, ...]

    def stop(self, stop_id: str) -> Stop:
        """The stop ``stop_id`` (:class:`UnknownStop` if none).

        >>> Catalogue("m", (), ()).stop("hall")
        Traceback (most recent call last):
        ...
        app.coordinator.virgil.exceptions.UnknownStop: no stop 'hall' in the museum of map 'm' (known: none)
        """
        for s in self.stops:
            if s.stop_id == stop_id:
                return s
        known = ", ".join(s.stop_id for s in self.stops) or "none"
        raise UnknownStop(f"no stop {stop_id!r} in the museum of map {self.map_id!r} (known: {known})",
                          field="stop_id")

    def item(self, media_id: str) -> MediaItem:
        """The media item ``media_id`` (:class:`UnknownMedia` if none)."""
        for m in self.media:
            if m.media_id == media_id:
                return m
        raise UnknownMedia(f"no multimedia item {media_id!r}", field="media_id")


def _need(d: dict[str, Any], key: str, where: str) -> Any:
    if key not in d:
        raise CatalogueInvalid(f"{where}: '{key}' is missing")
    return d[key]


def _num(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise CatalogueInvalid(f"{where} must be a finite number")
    return float(v)


def parse_catalogue(doc: Any) -> Catalogue:
    """Validate the decoded ``stops.json`` into a :class:`Catalogue` (:class:`CatalogueInvalid` saying where).

    >>> c = parse_catalogue({"map_id": "m",
    ...                      "media": [{"id": "a", "title": "A", "kind": "text", "file": "a.txt"}],
    ...                      "stops": [{"id": "hall", "name": "Hall", "x_m": 1, "y_m": 2, "media": ["a"]}]})
    >>> c.stop("hall").media_ids, c.item("a").file
    (('a',), 'a.txt')
    >>> parse_catalogue({"map_id": "m", "stops": [], "media": []}).stops
    ()
    """
    if not isinstance(doc, dict):
        raise CatalogueInvalid("the catalogue must be a JSON object")
    map_id = _need(doc, "map_id", "catalogue")
    media: list[MediaItem] = []
    for i, m in enumerate(_need(doc, "media", "catalogue")):
        where = f"media[{i}]"
        mid = _need(m, "id", where)
        if not isinstance(mid, str) or not _ID.match(mid):
            raise CatalogueInvalid(f"{where}.id must match {_ID.pattern}")
        kind = _need(m, "kind", where)
        if kind not in MEDIA_KINDS:
            raise CatalogueInvalid(f"{where}.kind must be one of {MEDIA_KINDS}")
        file, url = m.get("file"), m.get("url")
        if (file is None) == (url is None):
            raise CatalogueInvalid(f"{where}: give 'file' or 'url' (one of them)")
        if file is not None and (not isinstance(file, str) or not _FILE.match(file)):
            raise CatalogueInvalid(f"{where}.file must be a plain file name of the media folder")
        if url is not None and (not isinstance(url, str) or not url.startswith("https://")):
            raise CatalogueInvalid(f"{where}.url must be an https:// address")
        media.append(MediaItem(mid, str(_need(m, "title", where)), kind, file, url, str(m.get("credit", ""))))
    ids = [m.media_id for m in media]
    if len(set(ids)) != len(ids):
        raise CatalogueInvalid("media ids must be unique")
    stops: list[Stop] = []
    for i, s in enumerate(_need(doc, "stops", "catalogue")):
        where = f"stops[{i}]"
        sid = _need(s, "id", where)
        if not isinstance(sid, str) or not _ID.match(sid):
            raise CatalogueInvalid(f"{where}.id must match {_ID.pattern}")
        refs = tuple(s.get("media", ()))
        for r in refs:
            if r not in ids:
                raise CatalogueInvalid(f"{where}.media names {r!r}, which is not in media")
        stops.append(Stop(sid, str(_need(s, "name", where)), _num(_need(s, "x_m", where), f"{where}.x_m"),
                          _num(_need(s, "y_m", where), f"{where}.y_m"),
                          _num(s.get("theta_rad", 0.0), f"{where}.theta_rad"), str(s.get("description", "")),
                          refs))
    if len({s.stop_id for s in stops}) != len(stops):
        raise CatalogueInvalid("stop ids must be unique")
    return Catalogue(str(map_id), tuple(stops), tuple(media))
