"""The simulator's map loading on every real map, checked against the map_server previews (not the loader).

The format rules themselves (yaml, thresholds, negate, decoding) are tested with the reader they live in,
``tests/app/navigation/test_rosmap.py``."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from PIL import Image

from sim.robot.base import Pose2D
from sim.robot.maps import (
    CellClass,
    MapFormatError,
    MapMetadata,
    OccupancyGrid,
    grid_from_image,
    grid_from_rectangles,
    load_map,
)

MAPS = [
    ("collection_museum", "collection1-cropped.yaml", "preview.png"),
    ("g4s_office", "g4s_y2.yaml", "preview.png"),
    ("intel_lab", "intel.yaml", "preview.png"),
    ("mit_csail", "csail.yaml", "preview.png"),
    ("nav2_depot", "depot.yaml", "preview.png"),
    ("nav2_turtlebot3_world", "tb3_sandbox.yaml", "preview.png"),
    ("nav2_warehouse", "warehouse.yaml", "preview.png"),
    ("willow_garage", "willow-2010-02-18-0.10_walls.yaml", "preview_walls.png"),
    ("willow_garage", "willow-2010-02-18-0.10.yaml", "preview.png"),
]
# preview.png: how map_server reads the map: 254 free, 0 occupied, 205 unknown
PREVIEW_CLASS = {254: CellClass.FREE, 0: CellClass.OCCUPIED, 205: CellClass.UNKNOWN}


@pytest.mark.parametrize(("folder", "yaml_name", "preview"), MAPS)
def test_world_points_from_the_preview_land_in_the_right_class(datasets, folder, yaml_name, preview):
    d = datasets / "maps" / folder
    meta = yaml.safe_load((d / yaml_name).read_text())
    res = float(meta["resolution"])
    ox, oy, oyaw = (float(v) for v in meta["origin"])
    assert oyaw == 0.0
    img = np.asarray(Image.open(d / preview))
    h, w = img.shape[:2]
    grid = load_map(d / yaml_name)
    assert grid.shape == (h, w)
    assert grid.resolution_m == pytest.approx(res)
    rng = np.random.default_rng(0)
    for value, cls in PREVIEW_CLASS.items():
        rows, cols = np.nonzero(img == value)
        if rows.size == 0:
            continue
        pick = rng.choice(rows.size, size=min(200, rows.size), replace=False)
        r, c = rows[pick], cols[pick]
        # map_server: image row 0 is the top; origin is the bottom-left corner of the bottom-left pixel.
        # A point 30 % into the pixel (not its centre) also catches half-cell offsets.
        x = ox + (c + 0.3) * res
        y = oy + (h - 1 - r + 0.7) * res
        assert np.all(grid.classify(x, y) == cls), f"{folder}: pixel value {value}"
    # fractions: the same counts as the preview
    assert int(grid.occupied.sum()) == int((img == 0).sum())
    assert int(grid.free.sum()) == int((img == 254).sum())
    # off the map
    assert grid.classify(ox - 0.5 * res, oy)[()] == CellClass.OUTSIDE
    assert grid.classify(ox, oy + (h + 0.5) * res)[()] == CellClass.OUTSIDE


def test_willow_walls_are_unknown_with_the_original_yaml_and_occupied_with_the_walls_yaml(datasets):
    d = datasets / "maps" / "willow_garage"
    orig = load_map(d / "willow-2010-02-18-0.10.yaml")
    walls = load_map(d / "willow-2010-02-18-0.10_walls.yaml")
    # README: 0.2 % vs 2.5 % occupied, free unchanged
    assert orig.occupied.mean() == pytest.approx(0.002, abs=0.001)
    assert walls.occupied.mean() == pytest.approx(0.025, abs=0.002)
    assert np.array_equal(orig.free, walls.free)


def test_cell_world_round_trip_with_rotated_origin():
    g = OccupancyGrid(np.zeros((40, 30), bool), np.ones((40, 30), bool), 0.1, Pose2D(2.0, -1.0, 0.5))
    rows, cols = np.meshgrid(np.arange(40), np.arange(30), indexing="ij")
    x, y = g.cell_to_world(rows, cols)
    r2, c2 = g.world_to_cell(x, y)
    assert np.array_equal(r2, rows) and np.array_equal(c2, cols)
    # cell (0, 1)'s centre is 0.15 m along the rotated x axis and 0.05 m along the rotated y axis
    cx, cy = g.cell_to_world(0, 1)
    assert float(cx) == pytest.approx(2.0 + 0.15 * math.cos(0.5) - 0.05 * math.sin(0.5))
    assert float(cy) == pytest.approx(-1.0 + 0.15 * math.sin(0.5) + 0.05 * math.cos(0.5))


def test_grid_from_image_is_the_readers_classification_on_the_simulators_grid():
    img = np.array([[0, 50, 100, 150, 200, 205, 206, 254, 255]], dtype=np.uint8)
    meta = MapMetadata("x", 0.5, 1.0, 2.0, 0.0, negate=False, occupied_thresh=0.65, free_thresh=0.196)
    g = grid_from_image(img, meta)
    p = (255 - img[0].astype(float)) / 255
    assert np.array_equal(g.occupied[0], p > 0.65) and np.array_equal(g.free[0], p < 0.196)
    assert (g.resolution_m, g.origin) == (0.5, Pose2D(1.0, 2.0, 0.0)) and g.frame.row0 == "south"
    rgb = grid_from_image(np.repeat(img[..., None], 3, axis=2), meta)
    assert np.array_equal(rgb.occupied, g.occupied)


def test_bad_files_are_typed_errors(tmp_path):
    (tmp_path / "a.yaml").write_text("image: a.pgm\nresolution: 0.05\n")
    with pytest.raises(MapFormatError, match="origin"):
        load_map(tmp_path / "a.yaml")
    (tmp_path / "b.yaml").write_text("image: nothing.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(MapFormatError, match="cannot read map image"):
        load_map(tmp_path / "b.yaml")


def test_distance_transform_matches_brute_force():
    g = grid_from_rectangles(2.0, 1.5, 0.1, [(0.5, 0.5, 0.7, 0.6), (1.6, 0.0, 2.0, 0.2)])
    rows, cols = np.nonzero(g.occupied)
    rr, cc = np.mgrid[0 : g.shape[0], 0 : g.shape[1]]
    brute = np.min(np.hypot(rr[..., None] - rows, cc[..., None] - cols), axis=-1) * 0.1
    assert np.allclose(g.distance_to_occupied_m, brute)
