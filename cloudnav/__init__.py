"""The ``cloudnav`` command: runs the cloud, the agents, the simulators, and the whole system (``up``)."""
