"""The cloud's robot maps against the simulator's: the same reader (:mod:`app.navigation.rosmap`) behind
two adapters, cell for cell and point for point on the carried maps; map ids, PNG export, errors."""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from app.navigator.robots.maps import MapError, load_map, load_map_yaml, map_png, resolve_map_yaml
from sim.robot.maps import CellClass
from sim.robot.maps import load_map as sim_load_map

# the nine carried maps (willow_garage resolves to the original yaml, sorted first)
MAP_IDS = ["g4s_office", "collection_museum", "willow_garage", "intel_lab", "nav2_depot", "nav2_warehouse",
           "mit_csail", "nav2_turtlebot3_world", "willow_garage/willow-2010-02-18-0.10_walls"]


@pytest.mark.parametrize("map_id", MAP_IDS)
def test_cells_and_geometry_match_the_simulator(datasets, map_id):
    maps = datasets / "maps"
    ours = load_map(maps, map_id)
    ref = sim_load_map(resolve_map_yaml(maps, map_id))
    assert np.array_equal(ours.occupied, ref.occupied)
    assert np.array_equal(ours.free, ref.free)
    assert ours.resolution_m == ref.resolution_m
    rng = np.random.default_rng(1)
    b = ours.public()
    xs = np.array([c[0] for c in b["corners_xy_m"]])
    ys = np.array([c[1] for c in b["corners_xy_m"]])
    pts = np.stack([rng.uniform(xs.min() - 2, xs.max() + 2, 400),
                    rng.uniform(ys.min() - 2, ys.max() + 2, 400)], 1)
    names = {CellClass.FREE: "free", CellClass.OCCUPIED: "occupied", CellClass.UNKNOWN: "unknown",
             CellClass.OUTSIDE: "outside"}
    want = [names[int(c)] for c in ref.classify(pts[:, 0], pts[:, 1])]
    got = [ours.classify(float(x), float(y)) for x, y in pts]
    # points exactly on a cell border may fall either way in float: allow none to differ here
    assert got == want


def test_png_round_trip_keeps_the_classes_and_puts_the_top_row_first(datasets):
    m = load_map(datasets / "maps", "g4s_office")
    img = np.asarray(Image.open(io.BytesIO(map_png(m))))
    assert img.shape == m.occupied.shape
    flipped = img[::-1]
    assert np.array_equal(flipped == 0, m.occupied)
    assert np.array_equal(flipped == 254, m.free)
    # the map_server image itself is stored top row first: compare with the raw pixels
    raw = np.asarray(Image.open(resolve_map_yaml(datasets / "maps", "g4s_office").parent / "g4s_y2.pgm"))
    assert np.array_equal(img == 0, raw == 0)


def test_map_ids_resolve_by_folder_stem_or_path_and_refuse_traversal(datasets, tmp_path):
    maps = datasets / "maps"
    assert resolve_map_yaml(maps, "g4s_office").name == "g4s_y2.yaml"
    assert resolve_map_yaml(maps, "g4s_y2") == resolve_map_yaml(maps, "g4s_office")
    assert resolve_map_yaml(maps, "willow_garage/willow-2010-02-18-0.10_walls").name.endswith("_walls.yaml")
    for bad in ["../secrets", "a/../../b", "", "x y", "/etc/passwd"]:
        with pytest.raises(MapError):
            resolve_map_yaml(maps, bad)
    with pytest.raises(MapError, match="no map"):
        resolve_map_yaml(maps, "no_such_map")
    (tmp_path / "m.yaml").write_text("image: m.png\nresolution: 0.1\norigin: [1.0, 2.0, 0.0]\n")
    Image.fromarray(np.array([[0, 254, 254], [254, 254, 205]], np.uint8)).save(tmp_path / "m.png")
    m = load_map(tmp_path, "m")
    assert m.classify(1.05, 2.15) == "occupied" and m.classify(1.25, 2.05) == "unknown"
    assert m.classify(1.15, 2.05) == "free" and m.classify(0.99, 2.05) == "outside"


@pytest.mark.parametrize("text, what", [
    ("resolution: 0.05\norigin: [0, 0, 0]", "image"),
    ("image: a.pgm\nresolution: 0\norigin: [0, 0, 0]", "resolution"),
    ("image: a.pgm\nresolution: 0.05\norigin: [0, 0]", "origin"),
    ("image: a.pgm\nresolution: 0.05\norigin: [0, nan, 0]", "origin"),
    ("image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0]", "cannot read map image"),
])
def test_bad_files_are_map_errors_naming_the_field(tmp_path, text, what):
    (tmp_path / "m.yaml").write_text(text)
    with pytest.raises(MapError, match=what):
        load_map_yaml(tmp_path / "m.yaml")
