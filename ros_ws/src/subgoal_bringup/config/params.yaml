# The experiment's parameters: a standard ROS 2 parameters file, read by
#   ros2 launch subgoal_bringup experiment.launch.py [params_file:=FILE] [scenario:=...] [seed:=...]
#   subgoal-demo [--params-file FILE] [--scenario ...] [--seed ...]
# (subgoal_bringup/graph.py, which checks every name and value against what each node declares), and
# by any node itself: driver --ros-args --params-file FILE. Launch arguments and subgoal-demo options
# override the /** values.

# Shared: every node takes those it declares (never set these per node).
/**:
  ros__parameters:
    scenario: field3        # built-in name (field3, paper3) or a scenario YAML path
    seed: 1                 # simulator noise and drift, the executive's random actions
    real_time_factor: 0.0   # simulator speed / wall speed; 0 = as fast as the machine allows
    library: ""             # "": the paper's method, the library found or built for the scenario

# Per node: each node's own parameters (docs/parameters.md; the settable ones change at run time too:
# ros2 param set /driver max_speed 0.3).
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
