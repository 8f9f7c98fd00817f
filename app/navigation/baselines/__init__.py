"""The planners CloudNav is compared with (Tables 4.2, 4.3, 4.6): A* on length and RA* on grids
(:mod:`.grid`), RRT* through OMPL (:mod:`.rrtstar_ompl`) and dynamic RRT* [62] (:mod:`.dynamic_rrtstar`).
Pure, like the rest of :mod:`app.navigation`."""
