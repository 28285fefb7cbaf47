# A teleoperation command for control: rates that the control node integrates into its
# reference (clamped to the joint limits and speed limits). Send it again at least every
# deadman timeout (control's teleop_deadman_timeout, 0.3 s of sim time by default), or the arm
# comes to rest and holds.
std_msgs/Header header        # stamp: [sim time] when the command was sent; frame_id: base_link
string mode                   # "joint" or "task"
float64[4] velocity           # joint: swing, boom, stick, bucket rates [rad/s], in joint order
                              # task: x, y, z rates of the bucket pivot in base_link [m/s], q [rad/s]
