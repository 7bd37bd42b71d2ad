# Ring of three: the whole configuration turned by 120 degrees about the central block.
name: ring3
description: >-
  Ring of three around a central block: each object points at the block, and each goal is the next
  object's start, turned a third of a turn about the block (a 3-cycle). One object must go aside
  first; the others then follow round the ring (four transfers at best).
field: {width: 3.6, height: 3.6}
cell: 0.05
robot: {radius: 0.2, start: [0.4, 0.4, 0]}
obstacles:
  - {x: 1.5, y: 1.5, width: 0.6, height: 0.6}   # the central block
objects:
  - id: A
    size: [0.4, 0.3]
    start: [2.65, 1.8, 3.141592653589793]
    goal: [1.375, 2.536122, -1.0471975511965983]
    holding: [-0.45, 0, 0]
  - id: B
    size: [0.4, 0.3]
    start: [1.375, 2.536122, -1.0471975511965983]
    goal: [1.375, 1.063878, 1.0471975511965974]
    holding: [-0.45, 0, 0]
  - id: C
    size: [0.4, 0.3]
    start: [1.375, 1.063878, 1.0471975511965974]
    goal: [2.65, 1.8, -3.141592653589793]
    holding: [-0.45, 0, 0]
