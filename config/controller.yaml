# controller: what a deployment of the whole-body controller changes from the declared
# defaults (gains, stability, speed scaling). Every parameter, its default, unit and range:
# docs/parameters.md (tools/list_parameters.py).
controller:
  ros__parameters:
    use_sim_time: true              # lockstep: stamps come from the plant's states
