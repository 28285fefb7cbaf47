# Parameters of the autonomy_markers node. Units in brackets.
autonomy_markers:
  ros__parameters:
    use_sim_time: true   # markers stamped and paced in sim time (/clock)
    frame_id: base_link
    rate: 5.0            # [Hz] of sim time, at most
    path_step: 0.02      # [m] the executed path keeps a point every this far
