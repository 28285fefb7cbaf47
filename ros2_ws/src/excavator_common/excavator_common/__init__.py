"""Helpers that every node of the stack uses, on a robot as in simulation.

- `params`: parameters declared with units and ranges, refused with a reason;
- `qos`: the QoS profiles by role, defined once;
- `timeutil`: builtin_interfaces/Time to and from seconds, through rclpy's Time;
- `spin`: the one Jazzy main loop that spins nodes and shuts them down cleanly, and
  `background_node` for command-line clients;
- `health` (pure) and `diagnostics`: rate, latency and drop monitors, published on /diagnostics.

Nothing here imports the simulator, so a machine installs this package without it.
"""
