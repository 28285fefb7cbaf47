# Where the granular payload's particles are. Every particle is in exactly one of the counts.
std_msgs/Header header        # frame_id: world; stamp: [sim time]
uint32 total                  # number of particles in the scene
uint32 in_bucket              # inside the bucket's cavity
uint32 in_truck               # inside the truck bed (between its walls, above its floor)
uint32 spilled                # at rest outside the bucket and the bed (ground, machine, truck)
uint32 in_flight              # none of the above: moving outside the bucket and the bed
float64 particle_mass         # [kg] mass of one particle
