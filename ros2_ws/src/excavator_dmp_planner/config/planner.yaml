# Parameters of the dmp_planner node. Units in brackets.
dmp_planner:
  ros__parameters:
    use_sim_time: true   # plans, goals and their ages in sim time (/clock)
    dt: 0.01             # [s] plan sample spacing
    pos_tol: 0.04        # [m] the DMP hands over to the finishing blend with x, y, z this near
    q_tol: 0.04          # [rad] ... and q this near the goal
    vel_tol: 0.1         # [m/s], [rad/s] ... and every rate below this
    finish_time: 0.2     # [s] quintic blend to the goal at rest (0: none, the DMP alone)
    goal_max_age: 2.0    # [s] of sim time: an older /truck/load_goal is refused
    tau_scale: 1.0       # plan duration relative to the demonstration's
    speed_margin: 0.95   # joint speeds stay below this share of their limits
    n_basis: 100         # Gaussian kernels per dimension when learning
    K: 400.0             # [1/s^2] DMP spring constant at tau = 1 s (D = 2 sqrt(K))
    alpha: 5.0           # DMP phase decay: s(tau) = exp(-alpha)
    frame_id: base_link
    accept_timeout: 2.0  # [s] wall time to wait for control to accept an executed plan
    expected_joint_state_rate: 100.0  # [Hz] of sim time: /diagnostics warns below 80 %, errs below 50 %
    plan_latency_warn: 0.2   # [s] wall, plan_load computation p95: /diagnostics warns above, errs above 10x
