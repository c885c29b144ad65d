# The nominal robot's parameters (the paper's Table I), as the controller and observer believe
# them. Derived from urdf/mobile_manipulator.urdf; test/core/test_robot_parameters.py holds the
# two in agreement. SI units.
robot:
  wheel_gauge: 0.5          # W [m] distance between the driven wheels' contact points
  wheel_radius: 0.1         # R [m]
  total_mass: 44.4          # m [kg] whole robot
  wheel_inertia: 0.01       # I_W [kg m^2] one wheel about its axle
  yaw_inertia: 3.2883       # I_psi [kg m^2] whole robot about the vertical through base_link, arm at home
  base_mass: 27.0           # [kg] chassis 20, wheels 2 x 2, casters 2 x 0.5, pedestal 2
  arm_mass: 17.4            # [kg] arm links 1..7 and the 0.2 kg tool
  link_masses:              # [kg]
    arm_link_1: 4.0
    arm_link_2: 4.0
    arm_link_3: 3.0
    arm_link_4: 2.5
    arm_link_5: 2.0
    arm_link_6: 1.2
    arm_link_7: 0.7         # link 7 and the tool
  shoulder_height: 0.6      # [m] arm_joint_2 axis above the ground
  upper_arm_length: 0.4     # [m] arm_joint_2 to arm_joint_4
  forearm_length: 0.4       # [m] arm_joint_4 to arm_joint_6
  wrist_length: 0.15        # [m] arm_joint_6 to the tool point
  arm_home: [0.0, 0.5, 0.0, -1.2, 0.0, 0.7, 0.0]   # [rad] arm_joint_1..7
