# What perception sees around the machine that is neither the truck nor the machine itself, as
# upright cylinders standing on the ground. Perceived from the lasers (and stereo), never from
# the simulator's truth. The arrays have the same length, one entry per obstacle.
std_msgs/Header header        # frame_id: base_link; stamp: [sim time] of the newest scan used
uint32[] id                   # a track's id, kept while it is tracked
float64[] x                   # [m] centre in base_link
float64[] y                   # [m]
float64[] radius              # [m] (grown by the extraction's margin)
float64[] height              # [m] top above the ground; assumed (tall) where no sensor saw it
bool[] height_measured        # true: a sensor saw its top; false: height is the assumed one
float64[] vx                  # [m/s] ground velocity estimate
float64[] vy                  # [m/s]
