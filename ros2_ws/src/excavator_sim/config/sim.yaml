# Parameters of the simulator's nodes. Units in brackets; see each node's descriptors.
mujoco_sim:
  ros__parameters:
    real_time_factor: 1.0        # sim s per wall s; 0: as fast as possible
    n_particles: 100             # granular payload bodies
    particle_radius: 0.085       # [m]
    particle_mass: 16.0          # [kg]
    command_timeout: 0.2         # [s] of sim time before the brakes hold
    start_joints: [0.0, -0.60, 1.50, 2.20]   # [rad] swing, boom, stick, bucket
    truck_pose: [1.0, 6.0, 0.0]  # x [m], y [m], yaw [rad] in base_link
    clock_rate: 100.0            # [Hz]
    joint_state_rate: 100.0      # [Hz]
    ground_truth_rate: 10.0      # [Hz] /sim/truck_pose, /sim/payload
    clearance_rate: 50.0         # [Hz] /sim/clearance
    state_rate: 10.0             # [Hz] render state for the stereo process
    lockstep: true               # wait for the controller after each joint state while it commands
    lockstep_timeout: 0.5        # [s] wall time before going on without a command
    stereo_sync: true            # sim time waits for the stereo renderer on a slow machine
    stereo_sync_timeout: 2.0     # [s] wall time before going on without it
    enable_lasers: true
    laser_names: [upper, lower]
    laser_rate: 40.0             # [Hz]
    laser_noise_std: 0.01        # [m]
    seed: 0
mujoco_stereo:
  ros__parameters:
    use_sim_time: true           # images stamped with the physics' sim time
    width: 640                   # [px]
    height: 480                  # [px]
    rate: 10.0                   # [Hz] of sim time
