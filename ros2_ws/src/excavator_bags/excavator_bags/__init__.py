"""rosbag2 I/O for the stack, without the simulator.

- `bagio`: reading MCAP and sqlite3 bags (with recovery of killed MCAP recordings), writing
  zstd MCAP, and the `bag_info` command;
- `recorder`: `record_demo`, a byte-for-byte recorder on sim time;
- `player`: `play_bag`, which replays a bag with its /clock.
"""
