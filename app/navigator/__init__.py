"""The Navigation Manager (thesis §2.2.2, Fig. 2.1; the navigation layer of Fig. 6.1), one per vehicle.

* :mod:`app.navigator.maps` — the Map Manager: risk-map requests, jobs and stored versions, built by
  the pure core :mod:`app.riskmap` from the layer files read by :mod:`app.navigator.maps.formats`.
* :mod:`app.navigator.uav` — risk-aware path planning for drones: plan and repair requests on a
  stored risk map, run by the planners of :mod:`app.navigation`; QGroundControl ``.plan`` files.
* :mod:`app.navigator.robots` — robot navigation: the dynamic trajectory planner of Ch. 7 kept
  running per robot (the ``cloudnav navigator`` process) and the robot maps.

Adapter-side domain: file I/O allowed; the algorithms live in the pure cores.
"""
