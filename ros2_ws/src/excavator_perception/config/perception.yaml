# Parameters of the truck_pose_estimator node. Units in brackets; see the node's descriptors
# (excavator_perception/estimator_node.py) for every parameter and its range.
truck_pose_estimator:
  ros__parameters:
    use_sim_time: true
    base_frame: base_link
    truck_frame: truck       # the estimate on /tf: base_frame -> truck_frame
    use_lasers: true
    use_stereo: true
    image_transport: raw     # raw | compressed (stereo/*/image_raw/compressed; PNG is lossless)
    scan_topics: [scan/upper, scan/lower, scan/low]
    rate: 20.0               # [Hz] of sim time, laser estimates (the scans come at 40 Hz)
    max_latency: 0.1         # [s] wall: scans that waited longer are dropped
    scan_timeout: 0.5        # [s] sim: then stereo estimates are published on their own
    stereo_rate: 5.0         # [Hz] of sim time, at most
    stereo_skip_out_of_view: true  # while the lasers put the truck outside the cameras' view
    stereo_max_age: 1.0      # [s] sim: older stereo estimates are not fused
    prior_max_age: 2.0       # [s] sim: older estimates no longer seed the fit
    view_max_age: 0.5        # [s] sim: older laser estimates no longer skip out-of-view pairs
    left_camera: stereo_left     # cameras of excavator_description's model
    right_camera: stereo_right
    publish_points: true
    points_voxel: 0.05       # [m]
    self_filter_margin: 0.15 # [m]
    ground_height: 0.3       # [m]
    max_range: 20.0          # [m]
    num_disparities: 96      # [px] nearest stereo depth fx*B/96 = 1.7 m
    block_size: 5            # [px]
    max_depth: 16.0          # [m]
    stereo_threads: 1
    stereo_freeze_travel: 0.05  # [m] same pixels while a camera moves this far: frozen
    stereo_freeze_turn: 0.0175  # [rad] (1 deg) or turns this much
    laser_min_fitness: 0.85  # share of the cluster's points within 5 cm of the model
    laser_max_rmse: 0.03     # [m]
    stereo_min_fitness: 0.8  # share within 15 cm
    stereo_max_rmse: 0.09    # [m]
    max_position_std: 0.25   # [m] a less certain fit is not reported
    max_yaw_std: 0.06        # [rad]
    q_dump: 0.6              # [rad] bucket pitch at the dump goal (the load falls out at once)
    q_carry: 2.95            # [rad] pitch it comes in with: the clearance holds from it to q_dump
    clearance: 0.3           # [m] bucket's lowest point over the walls' top (every pitch)
    min_clearance: 0.2       # [m]
    comfort_radius: 5.0      # [m] pivots nearer the swing axis are moved out where the bed allows
    max_raise: 1.0           # [m]
    max_shift: 1.0           # [m]
    stats_period: 10.0       # [s] wall, rate/latency log line
    # /diagnostics: input rates below 80 % of these warn, below 50 % err (sim time)
    expected_joint_state_rate: 100.0  # [Hz]
    expected_scan_rate: 40.0          # [Hz] each scan topic
    expected_image_rate: 5.0          # [Hz] stereo/left/image_raw (the newest is kept: stereo_rate's worth)
    # perception/obstacles: laser points that are neither ground (ground_height), truck nor
    # machine, within max_range, as tracked upright cylinders (excavator_perception/obstacles.py)
    dig_zones: [0.0]                # x, y, radius [m] triples where the machine digs: echoes
                                    # there are soil, not obstacles (run_demo.sh gives the
                                    # pile's); [0.0]: none
    obstacle_cluster_gap: 0.3       # [m] laser points closer than this are one obstacle
    obstacle_min_points: 3          # laser points an obstacle needs (fewer: noise)
    obstacle_max_radius: 1.0        # [m] wider clusters (a wall) are cut into cylinders this size
    obstacle_truck_margin: 0.3      # [m] growth of the perceived truck's footprint (its points)
    obstacle_radius_margin: 0.1     # [m] growth of each published radius
    obstacle_gate: 1.0              # [m] a detection this near a track's prediction is that track
    obstacle_timeout: 1.0           # [s] sim: a track unseen this long is dropped
    obstacle_min_hits: 3            # laser cycles a track is seen in before it is published
    obstacle_accel_noise: 2.0       # [m/s^2] white acceleration of the velocity filter
    obstacle_position_noise: 0.03   # [m] std of a fitted centre
    obstacle_assumed_height: 10.0   # [m] where no sensor saw the top (height_measured false)
    obstacle_stereo_max_age: 1.0    # [s] sim: older stereo clouds give no heights
    obstacle_stereo_min_points: 10  # stereo points over the footprint needed for a height
    obstacle_height_margin: 0.25    # [m] added to the top that stereo saw (it loses ~0.1 m)
    obstacle_column_gap: 0.5        # [m] stereo points count from the ground up to a gap this wide
    obstacle_moving_distance: 0.5   # [m] velocity published once a track moved this far (else 0)
terrain:                   # the soil's height maps from the boom's stereo pair (terrain_node.py)
  ros__parameters:
    use_sim_time: true
    # PREFIX/{left,right}/image_raw and camera_info; cameras PREFIX_left/right of the model:
    # the cab's pair sees the pile's face, the boom's the bed (and the pile while digging)
    image_prefixes: [stereo, boom_stereo]
    rate: 1.0                      # [Hz] of sim time, each pair used at most
    mask_margin: 0.3               # [m] points this near the machine are not used
    scan_topics: [scan/low]        # lasers whose echoes go into the pile map (the face at 1.1 m)
    scan_rate: 2.0                 # [Hz] of sim time, each laser used at most
    density: 1600.0                # [kg/m^3] loose soil: the bed's mass = its volume x this
    resolution: 0.2                # [m] cells of both maps
    max_depth: 16.0                # [m] farther stereo points are not used
    min_points: 3                  # points a cell needs in one cloud to be updated
    # Free space in the pile map (terrain.py's TerrainMap.carve): cells that carve_min_rays
    # rays (the pairs' and the laser's, to their points) passed carve_tolerance under come
    # down to them, except within carve_margin of the rays' ends; carve_min_rays 0: off
    carve_margin: 0.4              # [m]
    carve_tolerance: 0.1           # [m]
    carve_min_rays: 2
    # The bucket's own volume (TerrainMap.sweep): the cells that its box crossed, at the joint
    # states every sweep_period, stand at most where it entered them (the cut just made,
    # which the bucket hides from the sensors); false: off
    bucket_sweep: true
    sweep_period: 0.05             # [s] of sim time
    truck_frame: truck
    base_frame: base_link
