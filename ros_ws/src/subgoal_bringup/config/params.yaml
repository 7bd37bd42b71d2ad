# The experiment's parameters, read by both
#   ros2 launch subgoal_bringup experiment.launch.py [params_file:=FILE] [scenario:=...] [seed:=...]
#   subgoal-demo [--params-file FILE] [--scenario ...] [--seed ...]
# (subgoal_bringup/graph.py). Launch arguments and subgoal-demo options override `graph:`.

# Shared: given to every node that declares them (never set these per node).
graph:
  scenario: field3        # built-in name (field3, paper3) or a scenario YAML path
  seed: 1                 # simulator noise and drift, the executive's random actions
  real_time_factor: 0.0   # simulator speed / wall speed; 0 = as fast as the machine allows
  library: ""             # "": the paper's method, the library found or built for the scenario

# Per node: ROS 2 parameters as in any parameters file (each node's own tunables; see docs/ros.md).
sim:
  ros__parameters: {}
driver:
  ros__parameters: {}
perception:
  ros__parameters: {}
explorer:
  ros__parameters: {}
executive:
  ros__parameters: {}
