# Ground truth from the simulator, for evaluation only: how close the machine comes to the truck.
std_msgs/Header header        # frame_id: world; stamp: [sim time]
float64 bucket_truck          # [m] least distance between the bucket's and the truck's geoms (< 0: penetration)
float64 arm_truck             # [m] least distance between the boom's or stick's and the truck's geoms
uint32 machine_truck_contacts # MuJoCo contacts between any machine geom and any truck geom
float64 machine_obstacle      # [m] least distance between any machine geom and any obstacle of
                              # /mujoco_sim/set_obstacles (inf: none placed)
uint32 machine_obstacle_contacts # MuJoCo contacts between any machine geom and any obstacle
