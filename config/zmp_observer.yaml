# zmp_observer: what a deployment of the ZMP disturbance observer changes from the declared
# defaults. Every parameter, its default, unit and range: docs/parameters.md.
zmp_observer:
  ros__parameters:
    use_sim_time: true              # lockstep: stamps come from the plant's states
