# One segment of a Cartesian goal, from the previous pose (or the start) to `pose`, in the
# goal's frame (base_link).

uint8 LIN = 0            # straight line
uint8 CIRC_INTERIM = 1   # circular arc through circ_point
uint8 CIRC_CENTER = 2    # circular arc about the centre circ_point, axis circ_axis

uint8 type

# End pose of the tool. An all-zero orientation quaternion keeps the previous orientation.
geometry_msgs/Pose pose

# CIRC_INTERIM: a point the arc passes through. CIRC_CENTER: the arc's centre.
geometry_msgs/Point circ_point
# CIRC_CENTER: the arc's axis (right-hand rule gives the direction of travel).
geometry_msgs/Vector3 circ_axis

# Radius (m) of the blend into the next segment; 0 stops at the pose.
float64 blend_radius
