# Parameters of the simulator's nodes. Units in brackets; see each node's descriptors.
mujoco_sim:
  ros__parameters:
    real_time_factor: 1.0        # sim s per wall s; 0: as fast as possible
    n_particles: 100             # granular payload bodies
    particle_radius: 0.085       # [m]
    particle_mass: 16.0          # [kg]
    command_timeout: 0.2         # [s] of sim time before the brakes hold
    sleep_tolerance: 0.01        # [m/s] braked and all slower than this for 0.1 s: the physics
                                 # sleeps until a command, a truck move or a reset (0: never)
    start_joints: [0.0, -0.60, 1.50, 2.20]   # [rad] swing, boom, stick, bucket
    truck_pose: [1.0, 6.0, 0.0]  # x [m], y [m], yaw [rad] in base_link
    truck_move_time: 1.0         # [s] of sim time a set_truck_pose glide takes; 0: at once
    max_obstacles: 8             # cylinder slots of set_obstacles (read-only)
    pile_enabled: false          # a soil pile to dig and a bed that keeps its load (read-only;
                                 # start_sim.sh --pile sets it and n_particles 240)
    pile_xy: [9.5, -1.5]         # [m] the pile's centre in base_link (read-only)
    pile_mass: 45000.0           # [kg] the pile at reset (read-only)
    clock_rate: 100.0            # [Hz]
    joint_state_rate: 100.0      # [Hz]
    ground_truth_rate: 10.0      # [Hz] /sim/truck_pose, /sim/payload
    clearance_rate: 50.0         # [Hz] /sim/clearance
    state_rate: 10.0             # [Hz] render state for the stereo process
    # Lockstep waits (sim time stands still while they last):
    lockstep: true               # wait for the controller after each joint state while it commands
    lockstep_timeout: 2.0        # [s] wall time, only while a controller is in the graph: one
                                 # that stops on purpose (e-stop, watchdog) does not say so
    stereo_sync: true            # wait for each render as long as the stereo process is in the
                                 # graph, however slow; no timeout (false: never wait)
    enable_lasers: true
    laser_names: [upper, lower, low]   # sites laser_<name>; low: 1.1 m up, for people
    laser_rate: 40.0             # [Hz]
    laser_noise_std: 0.01        # [m]
    seed: 0
mujoco_lasers:                   # the lasers' node (in the physics process)
  ros__parameters:
    # Injected faults (excavator_sim/faults.py), settable while running through
    # /mujoco_lasers/set_parameters (scripts/fault_test.sh does):
    # none | stop (no scans) | nan | inf (every range NaN or +inf)
    fault_laser_upper: none
    fault_laser_lower: none
    fault_laser_low: none
mujoco_stereo:
  ros__parameters:
    use_sim_time: true           # images stamped with the physics' sim time
    width: 640                   # [px]
    height: 480                  # [px]
    rate: 10.0                   # [Hz] of sim time
    boom_rate: 0.0               # [Hz] the boom pair (boom_stereo/...; read-only; 0: off;
                                 # start_sim.sh --pile sets 2.0)
    fault_stereo: none           # injected fault, settable while running: none | freeze (the
                                 # last pair's pixels again, with new stamps)
    compressed_format: png       # image_raw/compressed (only while subscribed): png | jpeg
    jpeg_quality: 90             # 1-100
    png_level: 1                 # 0-9 (1 is the fastest that compresses; bench_compression.py)
