"""The demo maps `cloudnav up` submits: valid requests, four distinct versions, the layers they promise."""

from __future__ import annotations

from app.navigator.maps.build import build_layers
from app.navigator.maps.schema import validate_request
from cloudnav.demo_maps import DEMO_AIRCRAFT, demo_requests


def test_demo_requests_validate_and_differ(datasets):
    specs = [validate_request(b, data_dir=datasets) for b in demo_requests()]
    assert len({s.key for s in specs}) == 4
    assert sorted({s.aircraft.id for s in specs}) == sorted(DEMO_AIRCRAFT)
    assert all(s.mission.altitude_m.mean == 50.0 for s in specs)
    helsinki = next(s for s in specs if "Helsinki" in s.label)
    lay = build_layers(helsinki, datasets)
    # population estimated from the OSM buildings: people only where the buildings are
    assert lay.population_density_ppl_per_m2.sum() > 0
    assert (lay.population_density_ppl_per_m2[lay.obstacle_height_m == 0] == 0).mean() > 0.95
    assert (lay.no_fly == -1).any()  # the fictitious zones
