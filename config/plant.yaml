# plant: what a deployment of the PyBullet world changes from the declared defaults.
#   plant --ros-args --params-file config/plant.yaml -p mode:=realtime
# Every parameter, its default, unit and range: docs/parameters.md (tools/list_parameters.py).
# scripts/start and scripts/demo set mode, scenario, gui and duration from their options.
plant:
  # e.g. push_duration [s sim time]: how long a /plant/push force acts (declared: 0.1)
  ros__parameters: {}
