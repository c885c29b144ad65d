"""zmp_mm_control: tip-over avoidance for a mobile manipulator by a ZMP disturbance observer."""
