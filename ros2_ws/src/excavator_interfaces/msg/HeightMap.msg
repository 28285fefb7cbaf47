# A height map of the soil from the sensors (excavator_perception's terrain node): the pile in
# the work area, or the load in the truck's bed.
std_msgs/Header header        # frame_id: base_link (the work area) or truck (the bed, in the
                              # perceived truck frame); stamp: [sim time] of the newest images
float64 origin_x              # [m] the centre of cell (0, 0) in frame_id
float64 origin_y              # [m]
float64 resolution            # [m] cell size
uint32 width                  # [cells] along x
uint32 height                 # [cells] along y
float64 floor                 # [m] z of the heights' zero in frame_id (ground; the bed's floor)
float32[] heights             # [m] above floor, row-major (row j: y = origin_y + j resolution);
                              # NaN where never seen
float32 seen_share            # [0, 1] share of the cells seen
float64 volume_m3             # [m^3] above the floor (the bed: the cells never seen filled in
                              # from their seen neighbours)
float64 mass_kg               # [kg] volume x the bulk density (the node's parameter)
float64 centre_offset_m       # [m] the bed: the load's centre of mass from the bed's centre,
                              # horizontally; the pile: 0
