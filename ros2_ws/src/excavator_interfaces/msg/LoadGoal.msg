# Where to dump: the bucket pose above the truck bed's centre, with clearance over the walls.
std_msgs/Header header        # frame_id: base_link; stamp: [sim time] of the sensor data used
float64[4] goal               # x, y, z [m] of the bucket pivot in base_link; q [rad] bucket pitch
string side                   # "left" or "right": the side of the machine the truck stands on
geometry_msgs/Pose truck_pose # the truck frame in base_link ([m], unit quaternion, yaw only)
float64 bed_height            # [m] height of the bed walls' top above the ground
