"""/tf from /joint_states, /tf_static and /robot_description from the one MJCF (core: core.py)."""
