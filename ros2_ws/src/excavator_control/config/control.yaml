# Parameters of the control process (scripts/start_control.sh): two nodes, one executor.
# Units in brackets; each node's descriptors say the same, with the allowed ranges.
# This file is the one place of these values: the nodes take their defaults from the copy
# installed in share/excavator_control/config (excavator_control/defaults.py), so a node started
# without --params-file gets them too. Every parameter of the two nodes must be here.
/**:
  ros__parameters:
    # Every timing in control is sim time (/clock). Set for all nodes (/**), so that a bare
    # `-p use_sim_time:=false` after --params-file overrides it (the node then warns).
    use_sim_time: true
joint_controller:
  ros__parameters:
    # Gains per joint, in joint order: swing, boom, stick, bucket. Changeable while running;
    # a negative or non-finite value is refused with a reason.
    kp: [4000000.0, 12000000.0, 6000000.0, 800000.0]     # [N*m/rad]
    ki: [8000000.0, 48000000.0, 24000000.0, 3200000.0]   # [N*m/(rad*s)]
    kd: [1500000.0, 2500000.0, 600000.0, 50000.0]        # [N*m*s/rad] on the velocity error
    i_limit: [40000.0, 300000.0, 100000.0, 40000.0]      # [N*m] largest integrator torque
    payload_kg: 1600.0           # [kg] mass in the bucket for the feed-forward (full: 1600)
    watchdog_timeout: 0.1        # [s] sim time without a fresh joint state: stop, brakes hold
    estop_stop_time: 0.5         # [s] longest damping to rest after an e-stop, then no commands
    estop_rest_speed: 0.01       # [rad/s] joint speed that counts as at rest after an e-stop
    settle_window: 0.2           # [s] at start-up / joint states back: held once every joint
    # stayed within estop_rest_speed * settle_window this long; until then nothing is commanded
    joint_names: [swing_joint, boom_joint, stick_joint, bucket_joint]  # command order (read-only)
    # Teleoperation (teleop/command): rates integrated into the reference within these limits.
    teleop_deadman_timeout: 0.3  # [s] of sim time without a command: come to rest and hold
    teleop_speed_fraction: 0.9   # [-] share of the model's joint velocity limits teleop may use
    teleop_task_speed_limit: 3.0  # [m/s] largest bucket pivot speed in task mode
    teleop_pitch_rate_limit: 1.2  # [rad/s] largest bucket pitch rate in task mode
    teleop_accel_limit: [0.3, 1.0, 1.5, 3.0]  # [rad/s^2] per joint (swing: a full bucket, reach)
    teleop_limit_margin: 0.02    # [rad] the reference stops this far inside the joint limits
    teleop_max_lead: 0.1         # [rad] largest lead of the reference over the measured joints
    # /diagnostics: the input rate below 80 % warns, below 50 % errs; a step p95 above warns,
    # above 4 times errs.
    expected_joint_state_rate: 100.0  # [Hz] of sim time
    step_latency_warn: 0.01      # [s] wall, joint state in to command out (the 100 Hz period)
    # The protective field (protective.py): the sweep of the running plan over the next
    # field_reaction_time + field_stop_time, against perception/obstacles.
    use_protective_field: true
    field_stop_time: 1.0         # [s] the arm's stopping time from full swing speed with a full
    # bucket, to rest under the brakes (measured: docs/SAFETY.md)
    field_reaction_time: 0.3     # [s] perception's latency plus the check's
    field_margin: 0.1            # [m] least distance between the machine and an obstacle (under
    # the planner's clearance, 0.15 m, so that a plan kept clear is not stopped)
    field_clear_time: 1.0        # [s] of sim time clear before a protective stop ends
    field_stale_time: 0.5        # [s] of sim time without perception/obstacles during a plan: stop
trajectory_follower:
  ros__parameters:
    frame_id: base_link          # frame of the plans and of control/status
    sample_period: 0.01          # [s] grid on which plans are resampled, checked and executed
    velocity_limit_fraction: 1.0  # [-] share of the model's joint velocity limits a plan may use
    effort_limit_fraction: 1.0   # [-] share of the effort limits a plan's feed-forward may use
    start_tolerance: 0.05        # [m] point 0 vs the measured pivot
    start_tolerance_pitch: 0.05  # [rad] point 0 vs the measured bucket pitch
    start_tolerance_joint: 0.1   # [rad] IK of point 0 vs the measured joints
    status_rate: 10.0            # [Hz] of sim time, control/status heartbeat (read-only)
    check_latency_warn: 0.5      # [s] wall, plan in to verdict: /diagnostics warns above (p95), errs above 4x
