# Parameters of the state_publisher node. Units in brackets; see the node's descriptors.
state_publisher:
  ros__parameters:
    use_sim_time: true      # /tf carries the stamps of /joint_states; /tf_static is stamped now
    model: ''               # MJCF of the machine; empty: excavator_description's excavator.xml
    publish_frequency: 0.0  # [Hz] of sim time, the most /tf messages a second; 0: one per joint state
    world_frame: world      # parent of base_link on /tf_static (the MJCF's pose); empty: none
    frame_prefix: ''        # put before every frame of the machine (two machines in one graph)
    expected_joint_state_rate: 100.0  # [Hz] of sim time: /diagnostics warns below 80 %, errs below 50 %
    max_age: 0.05           # [s] of sim time, a joint state's age at its /tf: warn above (p95), err above 4x
