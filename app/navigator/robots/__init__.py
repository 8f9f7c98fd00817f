"""Robot navigation, the cloud side (thesis Ch. 7, §9.2-9.3): the navigation manager of each robot.

* :mod:`.core` — pure per-robot bookkeeping around the dynamic planner of Ch. 7
  (:class:`~app.navigator.robots.core.NavigatorCore`); testable without Zenoh.
* :mod:`.maps` — robot maps (ROS map_server yaml + image) resolved by ``map_id``, and their PNG
  rendering for the dashboard.
* :mod:`.service` — the navigator process: a Zenoh client session to the cloud's router and the loop
  thread (OMPL holds the GIL: never run it in the API's process).
* :mod:`.view` — the API side: latest scan / control / path / events per robot, from the bus.
"""
