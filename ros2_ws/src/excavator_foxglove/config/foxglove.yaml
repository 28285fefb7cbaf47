# Parameters of the Foxglove bridge (scripts/start_foxglove.sh). Units in brackets; see the
# node's descriptors.
foxglove_bridge:
  ros__parameters:
    use_sim_time: true       # receive times and the server's time in sim time (/clock)
    port: 8765               # WebSocket port; 0: any free port (the log says which)
    address: 127.0.0.1       # 0.0.0.0 serves other machines too
    topics: ['.*']           # regular expressions, each matched against whole topic names
    rescan_period: 1.0       # [s] wall time between scans of the graph
    queue_depth: 10          # [messages] ROS subscription queue of a topic
    heavy_queue_depth: 2     # [messages] the same for images and point clouds: the newest
    client_backlog: 1024     # [messages] queued per client before its oldest is dropped
    server_name: excavator
