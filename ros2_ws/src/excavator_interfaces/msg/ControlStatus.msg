# What control is doing, for the planner, scripts and people. Published on change and at 10 Hz.
# The states: compare `code` with these constants; `state` says the same for people.
uint8 IDLE = 0        # no joint state yet: nothing is commanded
uint8 HOLDING = 1     # holding a pose (start-up, after teleop, a release, a reset)
uint8 EXECUTING = 2   # executing the trajectory of trajectory_stamp
uint8 DONE = 3        # that trajectory is done: holding its last point
uint8 REJECTED = 4    # the trajectory of trajectory_stamp was refused (message: why); holding.
                      # Said once while executing or in a fault, then the state goes on
uint8 TELEOP = 5      # an operator drives the arm (teleop/command)
uint8 WATCHDOG = 6    # no fresh joint states: nothing is commanded, the brakes hold
uint8 ESTOP = 7       # the emergency stop is engaged: brought to rest, then the brakes hold
uint8 STOPPED = 8     # control/stop: brought to rest, then the brakes hold until the next plan
uint8 PROTECTIVE = 9  # protective stop: something entered the field the plan would sweep in the
                      # arm's stopping time (message: what, where); brought to rest, then the
                      # brakes hold. Once the field has been clear for a while: STOPPED
std_msgs/Header header                        # stamp: [sim time]
uint8 code                                    # the state: one of the constants above
string state                                  # the same for people: idle | holding | executing
                                              # | done | rejected | teleop | watchdog | estop
                                              # | stopped | protective
string message                                # a sentence: why a plan was rejected, what stopped, ...
builtin_interfaces/Time trajectory_stamp      # header.stamp of the TaskTrajectory this is about
float64 progress                              # [0, 1] share of the trajectory's duration executed
float64[4] tracking_error                     # x, y, z [m], q [rad]: reference minus measured
float64 tracking_rms                          # [m] pivot error RMS over the trajectory (set when
                                              # it is done; 0 before and while executing)
float64 tracking_max                          # [m] largest pivot error over it (likewise)
