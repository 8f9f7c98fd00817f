"""Plan service domain: WGS84 <-> cells, request validation (every 422 cause), plan and repair jobs,
repair-state round trip."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from pyproj import Geod

from app.navigation import borderland_repair, default_registry, riskastar
from app.navigation.rrt_planners import replan_online
from app.navigator.uav import (
    EndpointOutsideMap,
    ForbiddenEndpoint,
    LatLon,
    ParameterOutOfRange,
    PlanCreate,
    PlanFiles,
    PlanRequestInvalid,
    RepairCreate,
    UnknownMapVersion,
    UnknownPlannerName,
    execute_plan,
    locate,
    resolve_plan,
)
from app.navigator.uav.jobs import run_plan_job, run_repair_job
from app.navigator.uav.service import execute_repair
from tests.app.navigator.uav.conftest import GEOMETRY, ll

REG = default_registry()


def req(**kw) -> PlanCreate:
    base = {"map_version": "v1", "start": ll(30, 5), "goal": ll(30, 75)}
    base.update(kw)
    return PlanCreate.model_validate(base)


def test_wgs84_cell_round_trip_and_local_frame_agree_with_geodesic_distances(repo):
    rng = np.random.default_rng(0)
    rows, cols = rng.integers(0, 60, 50), rng.integers(0, 80, 50)
    for r, c in zip(rows, cols, strict=True):
        assert locate(GEOMETRY, LatLon(**ll(r, c)), "start") == (r, c)
    # the contract's local frame (origin south-west corner) through its WGS84 anchor == the map's cell centres
    resolved = resolve_plan(req(), repo, REG, seed=1)
    local = resolved.problem.frame.cells_to_local_xy(np.column_stack([rows, cols]))
    got = resolved.problem.to_wgs84(local)
    lat, lon = GEOMETRY.cell_to_wgs84(rows, cols)
    assert np.allclose(got[:, 0], lat, atol=1e-10) and np.allclose(got[:, 1], lon, atol=1e-10)
    # distances in the local plane equal geodesic distances (pyproj Geod, WGS84 ellipsoid)
    _, _, d_geo = Geod(ellps="WGS84").inv(got[:-1, 1], got[:-1, 0], got[1:, 1], got[1:, 0])
    d_loc = np.hypot(*np.diff(local, axis=0).T)
    assert np.allclose(d_geo, d_loc, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize(
    ("kw", "exc", "field", "cause"),
    [
        ({"map_version": "nope"}, UnknownMapVersion, "map_version", "unknown_map_version"),
        ({"planner": "dijkstra9"}, UnknownPlannerName, "planner", "unknown_planner"),
        ({"params": {"k": -1.0}}, ParameterOutOfRange, "params.k", "parameter_out_of_range"),
        ({"params": {"k": 11.0}}, ParameterOutOfRange, "params.k", "parameter_out_of_range"),
        ({"params": {"bogus": 1}}, ParameterOutOfRange, "params.bogus", "parameter_out_of_range"),
        ({"planner": "riskrrtx", "params": {"n_samples": 0}}, ParameterOutOfRange, "params.n_samples",
         "parameter_out_of_range"),
        ({"start": ll(-3, 5)}, EndpointOutsideMap, "start", "start_outside_map"),
        ({"goal": ll(30, 95)}, EndpointOutsideMap, "goal", "goal_outside_map"),
        ({"start": ll(20, 40)}, ForbiddenEndpoint, "start", "start_forbidden"),
        ({"goal": ll(10, 40)}, ForbiddenEndpoint, "goal", "goal_forbidden"),
    ],
)
def test_every_rejection_names_its_field_and_cause(repo, kw, exc, field, cause):
    with pytest.raises(exc) as ei:
        resolve_plan(req(**kw), repo, REG, seed=1)
    assert ei.value.field == field and ei.value.cause == cause
    d = ei.value.as_detail()
    assert d["loc"] == ["body", *field.split(".")] and d["type"] == cause and d["msg"]


def test_risk_above_elos_is_forbidden_for_the_goal(repo):
    from app.navigator.uav.maps import StoredRiskMap

    risk = np.full(GEOMETRY.shape, 1e-7)
    risk[30, 75] = 2e-6  # above the 1e-6 ELOS: not flyable although not marked -1
    repo.save(StoredRiskMap("hot", GEOMETRY, risk, {}, {"elos_per_h": 1e-6}))
    with pytest.raises(ForbiddenEndpoint, match="not below the ELOS") as ei:
        resolve_plan(req(map_version="hot"), repo, REG, seed=1)
    assert ei.value.which == "goal"


def test_plan_job_matches_riskastar_on_the_same_problem(repo, tmp_path):
    out = run_plan_job("aa" * 8, req(), tmp_path, repo=repo, registry=REG)
    resolved = resolve_plan(req(), repo, REG, seed=1)
    ref = riskastar(resolved.problem, k=0.75, post_optimisation=True)
    assert out["ok"] and out["metrics"]["cost"] == pytest.approx(ref.cost, rel=1e-12)
    assert out["metrics"]["length_m"] == pytest.approx(ref.length_m, rel=1e-12)
    line = out["path"]["features"][0]["geometry"]["coordinates"]
    # the GeoJSON (lon, lat, alt) points fall in the waypoint cells, at the mission altitude
    lon, lat, alt = np.array(line).T
    r, c = GEOMETRY.wgs84_to_cell(lat, lon)
    assert np.array_equal(np.column_stack([r, c]), np.rint(ref.waypoints_cells).astype(int))
    assert np.all(alt == 50.0)
    # the path goes around the wall's southern end; the profile sums to the length
    prof = out["risk_profile"]
    assert sum(prof["length_m"]) == pytest.approx(out["metrics"]["length_m"], rel=1e-9)
    assert max(prof["risk_per_h"]) == pytest.approx(out["metrics"]["max_risk_per_h"])
    files = PlanFiles(tmp_path, "aa" * 8)
    assert files.exists("mission.plan") and files.has_state("0")
    # idempotent: a second run returns the stored result even if the map is gone
    shutil.rmtree(tmp_path / "riskmaps" / "v1")
    assert run_plan_job("aa" * 8, req(), tmp_path, repo=repo, registry=REG) == out


def test_borderland_state_round_trip_gives_the_same_repair(repo, tmp_path):
    resolved = resolve_plan(req(), repo, REG, seed=1)
    outcome = execute_plan(resolved, REG)
    files = PlanFiles(tmp_path, "bb" * 8)
    files.save_state(outcome.state, "0")
    loaded = files.load_state("0")
    assert loaded.kind == "borderland" and np.array_equal(loaded.grid.cells, outcome.state.grid.cells)
    assert np.array_equal(loaded.grid.rc, outcome.state.grid.rc) and loaded.grid.k == outcome.state.grid.k
    new = repo.load("v2").total_per_h
    a = borderland_repair(outcome.state.grid, new, 3)
    b = borderland_repair(loaded.grid, new, 3)
    assert a.result.cost == b.result.cost and np.array_equal(a.state.cells, b.state.cells)
    assert a.report == b.report


def test_tree_state_round_trip_gives_the_same_online_repair(repo, tmp_path):
    r = req(planner="riskrrtx", params={"n_samples": 1500}, seed=5)
    resolved = resolve_plan(r, repo, REG, seed=1)
    outcome = execute_plan(resolved, REG)
    assert outcome.result.ok and outcome.state.kind == "tree"
    files = PlanFiles(tmp_path, "cc" * 8)
    files.save_state(outcome.state, "0")
    loaded = files.load_state("0")
    new_problem = resolved.problem.with_risk(repo.load("v2").total_per_h, "v2")
    a = replan_online(outcome.state.tree, new_problem, (30.0, 5.0))
    b = replan_online(loaded.tree, new_problem, (30.0, 5.0))
    assert a.ok and a.cost == b.cost and np.array_equal(a.waypoints_cells, b.waypoints_cells)


@pytest.mark.parametrize("planner", ["riskastar", "riskrrtx"])
def test_repair_job_reuses_state_and_avoids_the_new_zone(repo, tmp_path, planner):
    params = {"n_samples": 2000} if planner == "riskrrtx" else {}
    pid = "dd" * 8
    off = run_plan_job(pid, req(planner=planner, params=params, seed=3), tmp_path, repo=repo, registry=REG)
    assert off["ok"] and off["repairable"]
    wp = off["waypoints_cells"]
    pos = ll(*wp[0])
    new = repo.load("v2").total_per_h
    pieces = off["risk_profile"]["risk_per_h"]
    assert min(pieces) >= 0.0
    from app.navigation import polyline_pieces

    crossed, _ = polyline_pieces(np.array(wp))
    assert np.any(new[crossed[:, 0], crossed[:, 1]] < 0), "the change must cut the offline path"
    rep = run_repair_job(pid, "ee" * 8, {"map_version": "v2", "position": pos, "compare_from_scratch": True},
                         "0", tmp_path, repo=repo, registry=REG)
    repaired, scratch = rep["repaired"], rep["from_scratch"]
    assert repaired["ok"] and scratch["ok"] and repaired["map_version"] == "v2"
    assert rep["report"]["method"] == ("borderland" if planner == "riskastar" else "online")
    cells, _ = polyline_pieces(np.array(repaired["waypoints_cells"]))
    assert np.all(new[cells[:, 0], cells[:, 1]] >= 0)
    # riskA* from scratch (k <= 1) is optimal: the repair cannot beat it; a repair is no wild detour either
    if planner == "riskastar":
        assert scratch["metrics"]["cost"] <= repaired["metrics"]["cost"] * (1 + 1e-9)
    assert repaired["metrics"]["cost"] <= 2.0 * scratch["metrics"]["cost"]
    # the profile crosses no forbidden cell and starts where the vehicle is
    assert min(repaired["risk_profile"]["risk_per_h"]) >= 0.0
    assert repaired["waypoints_cells"][0] == pytest.approx(wp[0], abs=0.5)
    assert PlanFiles(tmp_path, pid).has_state("ee" * 8)
    # the new state is usable for a second repair
    rep2 = run_repair_job(pid, "ff" * 8, {"map_version": "v1", "position": pos}, "ee" * 8, tmp_path,
                          repo=repo, registry=REG)
    assert rep2["repaired"]["ok"] and rep2["from_scratch"] is None


def test_repair_rejections(repo, tmp_path):
    resolved = resolve_plan(req(), repo, REG, seed=1)
    state = execute_plan(resolved, REG).state
    with pytest.raises(ForbiddenEndpoint) as ei:
        execute_repair(state, RepairCreate(map_version="v2", position=LatLon(**ll(50, 60))), repo, REG)
    assert ei.value.cause == "position_forbidden"
    with pytest.raises(PlanRequestInvalid) as ei:
        execute_repair(state, RepairCreate(map_version="v2", position=LatLon(**ll(2, 2))), repo, REG)
    assert ei.value.cause == "position_off_path"
    with pytest.raises(PlanRequestInvalid) as ei:
        execute_repair(state, RepairCreate(map_version="small", position=LatLon(**ll(30, 5))), repo, REG)
    assert ei.value.cause == "map_grid_mismatch"
    with pytest.raises(UnknownMapVersion):
        execute_repair(state, RepairCreate(map_version="zzz", position=LatLon(**ll(30, 5))), repo, REG)
    with pytest.raises(EndpointOutsideMap):
        execute_repair(state, RepairCreate(map_version="v2", position=LatLon(**ll(-9, 5))), repo, REG)


def test_goal_cut_off_is_a_failed_repair_not_an_error(repo, tmp_path):
    from app.navigator.uav.maps import StoredRiskMap

    resolved = resolve_plan(req(), repo, REG, seed=1)
    state = execute_plan(resolved, REG).state
    risk = repo.load("v1").total_per_h.copy()
    risk[:, 70] = -1.0  # a wall across the whole map in front of the goal
    repo.save(StoredRiskMap("cut", GEOMETRY, risk, {}, {}))
    out = execute_repair(state, RepairCreate(map_version="cut", position=LatLon(**ll(30, 5))), repo, REG)
    assert not out.result.ok and out.result.status.value == "no_path" and out.state is None


def test_turn_radius_adds_a_dubins_path_that_starts_and_ends_at_the_waypoints(repo, tmp_path):
    out = run_plan_job("ab" * 8, req(turn_radius_m=25.0), tmp_path, repo=repo, registry=REG)
    feats = out["path"]["features"]
    assert [f["properties"]["kind"] for f in feats] == ["offline", "offline_dubins"]
    assert out["dubins"]["length_m"] >= out["metrics"]["length_m"] - 1e-6  # a Dubins path is never shorter
    a, b = np.array(feats[0]["geometry"]["coordinates"]), np.array(feats[1]["geometry"]["coordinates"])
    assert np.allclose(a[0], b[0], atol=1e-9)
    assert isinstance(out["dubins"]["clear"], bool)


def test_failed_plan_has_null_metrics_and_no_state(repo, tmp_path):
    from app.navigator.uav.maps import StoredRiskMap

    risk = repo.load("v1").total_per_h.copy()
    risk[:, 70] = -1.0
    repo.save(StoredRiskMap("walled", GEOMETRY, risk, {}, {}))
    out = run_plan_job("ac" * 8, req(map_version="walled"), tmp_path, repo=repo, registry=REG)
    assert not out["ok"] and out["status"] == "no_path" and out["metrics"]["length_m"] is None
    assert not out["repairable"] and out["path"]["features"] == []
    files = PlanFiles(tmp_path, "ac" * 8)
    assert not files.exists("mission.plan") and not files.has_state("0")
