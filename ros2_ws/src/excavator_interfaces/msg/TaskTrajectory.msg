# A task-space plan for the bucket, flat so that numpy arrays pass straight into the fields.
# A 1000-point plan as nested point messages cost about 15 ms in rclpy; this layout about 1 ms.
std_msgs/Header header        # frame_id: base_link; stamp: [sim time] the plan starts
string[] dims                 # ["x", "y", "z", "q"]
float64[] time_from_start     # [s] one per point, from the plan's start
float64[] positions           # row-major (points x dims): [m] for x, y, z; [rad] for q
float64[] velocities          # same layout: [m/s], [rad/s]
float64[] accelerations       # same layout: [m/s^2], [rad/s^2]
# Optional: (points x 4 joints) row-major, in excavator_description's joint order (swing, boom,
# stick, bucket) [N*m]: the efforts the plan expects to need against forces from outside the
# machine's own dynamics, fed forward on top of the controller's model (gravity with the
# payload, inertia): a dig's predicted soil resistance. Empty: none.
float64[] efforts
