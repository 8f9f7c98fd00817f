"""The cloud side of robot navigation (thesis Ch. 7, §9.2-9.3): the navigation manager process.

* :mod:`app.robotnav.core` — pure per-robot bookkeeping around the dynamic planner of Ch. 7
  (:class:`~app.robotnav.core.NavigatorCore`); testable without Zenoh.
* :mod:`app.robotnav.maps` — robot maps (ROS map_server yaml + image) resolved by ``map_id``, and their
  PNG rendering for the dashboard.
* :mod:`app.robotnav.service` — the navigator process: a Zenoh client session to the cloud's router and
  the loop thread (OMPL holds the GIL: never run it in the API's process).
* :mod:`app.robotnav.view` — the API side: latest scan / control / path / events per robot, from the bus.
"""
