# Where the soil is, by mass (the simulator's ground truth; excavator_sim/soil_sim.py). Material
# is never made or lost: pile + bucket + truck + spilled + in flight = total, in every step.
std_msgs/Header header        # frame_id: world; stamp: [sim time]
float64 pile_kg               # [kg] in the pile
float64 bucket_kg             # [kg] in the bucket's cavity (and cut, less than one particle, not
                              # yet drawn as a particle)
float64 truck_kg              # [kg] in the truck bed (at rest in its height field, and moving)
float64 spilled_kg            # [kg] at rest outside the bucket, the bed and the pile
float64 in_flight_kg          # [kg] moving outside the bucket and the bed
float64 total_kg              # [kg] all the soil in the scene
float64 dug_kg                # [kg] taken into the bucket from the pile since the reset
float64 truck_centre_offset_m # [m] the load's centre of mass in the bed from the bed's centre,
                              # horizontally (0 when the bed is empty)
