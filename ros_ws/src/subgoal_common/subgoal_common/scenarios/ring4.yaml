# Ring of four: the whole configuration turned by 90 degrees about the central block.
name: ring4
description: >-
  Ring of four around a central block: each object points at the block, and each goal is another
  object's start turned a quarter of a turn about the block (a 4-cycle). One temporary move breaks
  the cycle (five transfers at best); with reduction, the paper's random use of a series costs
  more here than no series at all (issue 16), which the planner-made series should fix.
field: {width: 3.6, height: 3.6}
cell: 0.05
robot: {radius: 0.2, start: [0.4, 0.4, 0]}
obstacles:
  - {x: 1.5, y: 1.5, width: 0.6, height: 0.6}   # the central block
objects:
  - id: A
    size: [0.4, 0.3]
    start: [2.65, 1.8, 3.141592653589793]
    goal: [1.8, 2.65, -1.5707963267948966]
    holding: [-0.45, 0, 0]
  - id: B
    size: [0.4, 0.3]
    start: [1.8, 2.65, -1.5707963267948966]
    goal: [0.95, 1.8, 0]
    holding: [-0.45, 0, 0]
  - id: C
    size: [0.4, 0.3]
    start: [0.95, 1.8, 0]
    goal: [1.8, 0.95, 1.5707963267948966]
    holding: [-0.45, 0, 0]
  - id: D
    size: [0.4, 0.3]
    start: [1.8, 0.95, 1.5707963267948966]
    goal: [2.65, 1.8, -3.141592653589793]
    holding: [-0.45, 0, 0]
