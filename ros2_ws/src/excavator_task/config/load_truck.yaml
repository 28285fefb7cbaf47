# Parameters of the load_truck node (scripts/start_task.sh): the action excavator/load_truck.
# Units in brackets; the node's descriptors say the same, with the allowed ranges. Times are
# sim time.
load_truck:
  ros__parameters:
    use_sim_time: true          # every wait is in sim time (/clock)
    full_bucket_kg: 1600.0      # [kg] a full bucket: control's payload_kg during the load, and
                                # what each dump adds to the bed's estimate (feedback, result)
    max_passes: 20              # [-] goals asking for more passes are refused
    goal_timeout: 20.0          # [s] for a fresh dump goal on truck/load_goal
    goal_fresh: 1.0             # [s] a dump goal counts as fresh within this of now
    goal_settle: 0.5            # [s] and only when stamped this long after the pass began
    service_timeout: 10.0       # [s] for control to answer a payload_kg change or the stop
    motion_timeout: 40.0        # [s] from plan_load to control reporting the motion done
    dump_dwell: 0.8             # [s] after the load motion, for the bucket to empty (0.65 s
                                # measured on the default truck)
    timing: optimal             # plan_load's timing of the load and the return: optimal
                                # (TOPP-RA along the DMP's path) or demonstration (uniform tau)
    return_time_scale: 0.8      # [-] the return's duration over its demonstration's (with the
                                # demonstration's timing only)
    return_pitch: 2.2           # [rad] bucket pitch at the end of the return (opened)
    control_silence: 1.0        # [s] no control/status (10 Hz heartbeat) this long during a
                                # motion: control is down, the goal fails (ERROR_CONTROL)
    feedback_rate: 5.0          # [Hz] feedback between the changes of phase (read-only)
    scout_entries: 3            # the whole truck: the best this many entries to the next cut
                                # are each planned as a dig (not executed; about 1.5 s each)
                                # and the one predicted to fill most is dug; 1: the
                                # corridor's best, not planned first
    take_prior: 0.8             # [-] the whole truck: what a cut takes of its predicted
                                # fill before any load is weighed (the runs' median: 0.8); the
                                # first cut is fitted to the fill wanted over this; 1: none
    check_return: true          # the whole truck: before each load to a dump spot, the way
                                # back from it is planned (not executed); refused for the
                                # truck: another spot
    weigh: true                 # the whole truck: the bed's load is the sum of the loads
                                # weighed from the joints' efforts in each load motion
                                # (on-board weighing); false: perception/bed_map's mass
                                # (read-only)
