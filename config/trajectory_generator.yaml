# trajectory_generator: what a deployment changes from the declared defaults (limits,
# workspace, blending). Every parameter, its default, unit and range: docs/parameters.md.
trajectory_generator:
  ros__parameters:
    use_sim_time: true              # lockstep: stamps come from /clock
