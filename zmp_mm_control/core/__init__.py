"""ROS-free core: numpy + pinocchio, plain data in and out, dt as a float [s]."""
