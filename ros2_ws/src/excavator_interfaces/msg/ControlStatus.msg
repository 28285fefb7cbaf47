# What control is doing, for the planner, scripts and people. Published on change and at 10 Hz.
std_msgs/Header header                        # stamp: [sim time]
string state                                  # idle | holding | executing | done | rejected | watchdog | estop | teleop
string message                                # a sentence: why a plan was rejected, what stopped, ...
builtin_interfaces/Time trajectory_stamp      # header.stamp of the TaskTrajectory this is about
float64 progress                              # [0, 1] share of the trajectory's duration executed
float64[4] tracking_error                     # x, y, z [m], q [rad]: reference minus measured
