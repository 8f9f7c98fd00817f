"""GridFrame: the one grid frame (cells <-> local metres <-> WGS84), its conventions and every seam's frame.

Each seam's old conversion is written out here as an oracle (the formulas the modules had before they
shared the frame), so a change of convention shows up as a failure, not as a silent shift.
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from app.navigation.contract import PlanningProblem
from app.navigation.exceptions import InvalidParameter
from app.navigation.frame import FORBIDDEN, GridFrame
from app.navigation.risk_integral import GridGeometry

RNG = np.random.default_rng(42)

FRAMES = [
    GridFrame(30, 40, 5.0, "north"),                                    # planning contract
    GridFrame(30, 40, 5.0, "south"),                                    # sampling kernels
    GridFrame.centred(37, 53, 10.0, 45.07, 7.68),                        # risk map
    GridFrame(73, 65, 0.05, "south", -12.2, 3.4, 0.0),                   # robot map
    GridFrame(40, 30, 0.1, "south", 2.0, -1.0, 0.5),                     # robot map, rotated origin
    GridFrame(12, 9, 3.3, "north", 100.0, -50.0, -1.2, 60.17, 24.94),    # everything at once
]


@pytest.mark.parametrize("frame", FRAMES, ids=lambda f: f"{f.row0}-{f.cell_size_m}-{f.yaw_rad}")
def test_cell_local_cell_round_trips(frame: GridFrame) -> None:
    rows, cols = frame.shape
    r = RNG.uniform(-0.5, rows - 0.5, 500)
    c = RNG.uniform(-0.5, cols - 0.5, 500)
    r2, c2 = frame.local_to_cell_float(*frame.cell_to_local(r, c))
    assert np.allclose(r2, r, atol=1e-9) and np.allclose(c2, c, atol=1e-9)
    # integer cells: centre -> the same cell; the (N, 2) forms agree with the tuple forms
    ri, ci = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    x, y = frame.cell_to_local(ri, ci)
    r3, c3 = frame.local_to_cell(x, y)
    assert np.array_equal(r3, ri) and np.array_equal(c3, ci)
    xy = frame.cells_to_local_xy(np.column_stack([r, c]))
    assert np.array_equal(xy, np.column_stack(frame.cell_to_local(r, c)))
    assert np.allclose(frame.local_xy_to_cells(xy), np.column_stack([r, c]), atol=1e-9)
    u, v = frame.local_to_grid_m(x, y)
    x2, y2 = frame.grid_m_to_local(u, v)
    assert np.allclose(x2, x, atol=1e-9) and np.allclose(y2, y, atol=1e-9)


@pytest.mark.parametrize("frame", FRAMES, ids=lambda f: f"{f.row0}-{f.cell_size_m}-{f.yaw_rad}")
def test_centre_and_corners_of_a_cell(frame: GridFrame) -> None:
    """Integer cell coordinates are centres; a point 30 % into a cell from any corner is in that cell,
    and the grid-aligned corner of the bottom-left cell is the origin pose."""
    rows, cols = frame.shape
    res = frame.cell_size_m
    for r, c in [(0, 0), (rows - 1, cols - 1), (rows // 2, cols // 3)]:
        v_row = r if frame.row0 == "south" else rows - 1 - r  # rows counted from the bottom
        u0, v0 = c * res, v_row * res                          # the cell's bottom-left corner
        for fu, fv in [(0.3, 0.3), (0.7, 0.3), (0.3, 0.7), (0.7, 0.7)]:
            x, y = frame.grid_m_to_local(u0 + fu * res, v0 + fv * res)
            assert tuple(int(k) for k in frame.local_to_cell(x, y)) == (r, c)
        xc, yc = frame.cell_to_local(r, c)
        uc, vc = frame.local_to_grid_m(xc, yc)
        assert float(uc) == pytest.approx(u0 + 0.5 * res) and float(vc) == pytest.approx(v0 + 0.5 * res)
    ox, oy = frame.grid_m_to_local(0.0, 0.0)
    assert (float(ox), float(oy)) == (frame.origin_x_m, frame.origin_y_m)
    # the bottom-left cell's outer corner in cell coordinates
    corner_row = -0.5 if frame.row0 == "south" else rows - 0.5
    assert np.allclose(frame.local_to_cell_float(ox, oy), (corner_row, -0.5))


def test_row_order_and_reindexing() -> None:
    north = GridFrame(3, 2, 1.0, "north")
    south = north.with_row0("south")
    assert south.with_row0("north") == north and north.with_row0("north") is north
    # the same point is row 0 from the north and row 2 from the south
    assert [int(v) for v in north.local_to_cell(0.5, 2.5)] == [0, 0]
    assert [int(v) for v in south.local_to_cell(0.5, 2.5)] == [2, 0]
    a = np.arange(6).reshape(3, 2)
    b = north.rows_to(south, a)
    assert np.array_equal(b, a[::-1]) and np.shares_memory(a, b)  # a view, not a copy
    assert north.rows_to(north, a) is a
    # a value stays at its place in the local frame
    xs, ys = north.cell_to_local(*np.nonzero(a == 4))
    assert int(b[south.local_to_cell(xs, ys)][0]) == 4
    with pytest.raises(InvalidParameter):
        north.rows_to(south, np.zeros((2, 2)))


def test_border_points_belong_to_the_cell_of_the_higher_index() -> None:
    """A point on the border between two cells goes to the one whose index is higher, in the direction
    the frame counts: above it from the south, below it from the north."""
    south, north = GridFrame(4, 4, 1.0, "south"), GridFrame(4, 4, 1.0, "north")
    assert [int(v) for v in south.local_to_cell(1.0, 1.0)] == [1, 1]  # rows 0 | 1 meet at y = 1
    assert [int(v) for v in north.local_to_cell(1.0, 1.0)] == [3, 1]  # rows 2 | 3 (from the top) meet there


@pytest.mark.parametrize("lat0", [-33.9, 0.0, 45.07, 60.17, 84.0])
def test_wgs84_round_trip_within_1e_9_deg(lat0: float) -> None:
    for frame in (GridFrame.centred(400, 500, 10.0, lat0, 7.0),
                  GridFrame(400, 500, 10.0, "north", 0.0, 0.0, 0.0, lat0, 7.0),
                  GridFrame(400, 500, 10.0, "south", -300.0, 20.0, 0.4, lat0, -179.9)):
        lat = lat0 + RNG.uniform(-0.015, 0.015, 300)
        lon = float(frame.anchor_lon_deg or 0.0) + RNG.uniform(-0.02, 0.02, 300)
        lat2, lon2 = frame.local_to_wgs84(*frame.wgs84_to_local(lat, lon))
        assert np.max(np.abs(lat2 - lat)) < 1e-9 and np.max(np.abs(lon2 - lon)) < 1e-9
        r, c = np.meshgrid(np.arange(0, 400, 7), np.arange(0, 500, 11), indexing="ij")
        r2, c2 = frame.wgs84_to_cell(*frame.cell_to_wgs84(r, c))
        assert np.array_equal(r2, r) and np.array_equal(c2, c)
        # the anchor is the grid centre, whatever the local origin
        clat, clon = frame.local_to_wgs84(*frame.centre_local_m)
        assert float(clat) == pytest.approx(lat0, abs=1e-12) and float(clon) == pytest.approx(
            frame.anchor_lon_deg, abs=1e-12)


def test_moving_the_local_origin_keeps_cells_and_wgs84() -> None:
    centred = GridFrame.centred(60, 80, 10.0, 60.1699, 24.9384)
    corner = centred.with_origin_at_corner()
    r, c = RNG.uniform(0, 59, 100), RNG.uniform(0, 79, 100)
    lat1, lon1 = centred.cell_to_wgs84(r, c)
    lat2, lon2 = corner.cell_to_wgs84(r, c)
    assert np.allclose(lat1, lat2, atol=1e-12, rtol=0) and np.allclose(lon1, lon2, atol=1e-12, rtol=0)
    x1, y1 = centred.cell_to_local(r, c)
    x2, y2 = corner.cell_to_local(r, c)
    assert np.allclose(x2 - x1, 400.0) and np.allclose(y2 - y1, 300.0)


def test_each_seam_keeps_its_old_formulas() -> None:
    """The conversions each module had before the frame (oracles), on that module's frame."""
    # planning contract: x = (col + 0.5) * cell, y = (n_rows - row - 0.5) * cell -- bit for bit
    p = PlanningProblem(np.zeros((50, 40)), 2.5, (0, 0), (0, 0))
    cells = RNG.uniform(-0.5, 49.5, (200, 2))
    old = np.column_stack([(cells[:, 1] + 0.5) * 2.5, (50 - cells[:, 0] - 0.5) * 2.5])
    assert np.array_equal(p.frame.cells_to_local_xy(cells), old)
    xy = RNG.uniform(0, 100, (200, 2))
    old_cells = np.column_stack([50 - xy[:, 1] / 2.5 - 0.5, xy[:, 0] / 2.5 - 0.5])
    assert np.array_equal(p.frame.local_xy_to_cells(xy), old_cells)
    # sampling kernels: the contract's field flipped once, origin at the south-west corner
    kernel = p.frame.with_row0("south")
    assert GridGeometry.from_frame(kernel) == GridGeometry(0.0, 0.0, 2.5)
    risk = RNG.uniform(0, 1, (50, 40))
    assert np.array_equal(p.frame.rows_to(kernel, risk), risk[::-1])
    # robot maps (ROS map_server): floor((R(-yaw) (p - origin)) / res), centres (k + 0.5) * res -- bit for bit
    for yaw in (0.0, 0.5):
        f = GridFrame(40, 30, 0.1, "south", 2.0, -1.0, yaw)
        x, y = RNG.uniform(-2, 6, 300), RNG.uniform(-3, 5, 300)
        cs, sn = math.cos(yaw), math.sin(yaw)
        dx, dy = x - 2.0, y + 1.0
        gx, gy = cs * dx + sn * dy, -sn * dx + cs * dy
        got = np.column_stack(f.local_to_grid_cells(x, y))
        assert np.array_equal(got, np.column_stack([gx / 0.1, gy / 0.1]))
        rr, cc = f.local_to_cell(x, y)
        assert np.array_equal(rr, np.floor(gy / 0.1)) and np.array_equal(cc, np.floor(gx / 0.1))
        to_cells = f.grid_cells_fn()
        assert all(to_cells(float(a), float(b)) == (float(u), float(v))
                   for a, b, u, v in zip(x, y, gx / 0.1, gy / 0.1, strict=True))
        ri, ci = RNG.integers(0, 40, 50), RNG.integers(0, 30, 50)
        u, v = (ci + 0.5) * 0.1, (ri + 0.5) * 0.1
        wx, wy = f.cell_to_local(ri, ci)
        assert np.array_equal(wx, 2.0 + cs * u - sn * v) and np.array_equal(wy, -1.0 + sn * u + cs * v)
    # risk map (centre origin): east = (c + 0.5 - cols/2) * cell -- equal to the last bits
    g = GridFrame.centred(37, 53, 3.3, 45.0, 7.0)
    r, c = RNG.uniform(0, 36, 300), RNG.uniform(0, 52, 300)
    e, n = g.cell_to_local(r, c)
    assert np.allclose(e, (c + 0.5 - 53 / 2) * 3.3, rtol=0, atol=1e-12)
    assert np.allclose(n, (37 / 2 - r - 0.5) * 3.3, rtol=0, atol=1e-12)


def test_forbidden_value_and_mask() -> None:
    f = GridFrame(1, 4, 1.0)
    assert FORBIDDEN == -1.0
    assert f.forbidden_mask([[FORBIDDEN, -1e-300, np.nan, 0.0]]).tolist() == [[True, True, True, False]]
    with pytest.raises(InvalidParameter):
        f.forbidden_mask(np.zeros((2, 2)))


def test_frames_pickle_compare_and_hash_by_their_fields() -> None:
    f = GridFrame.centred(10, 10, 10.0, 45.0, 7.0)
    f.local_to_wgs84(0.0, 0.0)  # fills the cached pyproj objects
    g = pickle.loads(pickle.dumps(f))
    assert g == f and hash(g) == hash(f) and "_to_wgs84" not in g.__dict__
    to_wgs84 = pickle.loads(pickle.dumps(f.local_xy_to_wgs84))
    assert np.array_equal(to_wgs84(np.zeros((1, 2))), f.local_xy_to_wgs84(np.zeros((1, 2))))


@pytest.mark.parametrize(("kw", "field"), [
    ({"rows": 0}, "rows"), ({"cols": 2.5}, "cols"), ({"cell_size_m": 0.0}, "cell_size_m"),
    ({"cell_size_m": math.inf}, "cell_size_m"), ({"row0": "up"}, "row0"),
    ({"origin_x_m": math.nan}, "origin_x_m"), ({"anchor_lat_deg": 45.0}, "anchor_lat_deg"),
    ({"anchor_lat_deg": 89.0, "anchor_lon_deg": 0.0}, "anchor_lat_deg"),
    ({"anchor_lat_deg": 0.0, "anchor_lon_deg": 181.0}, "anchor_lon_deg"),
])
def test_invalid_frames_name_the_field(kw: dict[str, object], field: str) -> None:
    args: dict[str, object] = {"rows": 2, "cols": 2, "cell_size_m": 1.0, **kw}
    with pytest.raises(InvalidParameter) as e:
        GridFrame(**args)  # type: ignore[arg-type]
    assert e.value.name == field


def test_a_frame_without_anchor_refuses_wgs84() -> None:
    f = GridFrame(3, 3, 0.05, "south", 1.0, 2.0)
    assert not f.has_wgs84
    for call in (lambda: f.local_to_wgs84(0.0, 0.0), lambda: f.wgs84_to_cell(45.0, 7.0), lambda: f.local_crs):
        with pytest.raises(InvalidParameter, match="no WGS84 anchor"):
            call()
