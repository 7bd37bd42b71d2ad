# The field of the paper's real experiment (Fig. 7): 2.7 m x 3.5 m, objects A, B and C.
# The goals lie one behind the other in a bay along the top wall (A deepest, then B,
# then C), so the objects must reach their goals in the order A, B, C. The robot starts
# in the lower-left corner knowing only the map; the objects are spread over the field
# so that exploration finds them one at a time.
name: field3
description: >-
  The field of the paper's real experiment (Fig. 7), 2.7 m x 3.5 m: the goals of A, B and C lie one
  behind the other in a bay along the top wall (A deepest), so the objects must reach their goals in
  the order A, B, C. The objects are spread over the field so that exploration finds them one at a
  time: the scenario of `make demo` and the whole node graph.
field: {width: 2.7, height: 3.5}
cell: 0.05
robot: {radius: 0.2, start: [0.4, 0.4, 0.0]}
obstacles:
  - {x: 1.0, y: 2.75, width: 1.7, height: 0.1}     # the bay's lower wall, open to the left
objects:
  - id: A
    size: [0.4, 0.3]
    start: [0.55, 1.6, 1.5707963267948966]
    goal: [2.45, 3.175, 0.0]
    holding: [-0.45, 0.0, 0.0]
  - id: B
    size: [0.4, 0.3]
    start: [1.95, 1.2, 3.141592653589793]
    goal: [1.95, 3.175, 0.0]
    holding: [-0.45, 0.0, 0.0]
  - id: C
    size: [0.4, 0.3]
    start: [1.45, 2.3, 0.0]
    goal: [1.45, 3.175, 0.0]
    holding: [-0.45, 0.0, 0.0]
