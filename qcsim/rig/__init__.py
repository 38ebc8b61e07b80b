"""The rig and its physics: parameters, the MJCF, the equations, the analytic model, roads, simulators."""
