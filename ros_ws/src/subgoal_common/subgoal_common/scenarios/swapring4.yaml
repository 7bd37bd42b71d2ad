# Two swap pairs around a central block, the robot's start not given.
name: swapring4
description: >-
  Four objects around a central block, in two swap pairs across it: A and D (west and east), B and
  C (north and south) change places, each turned to point at the block again (one temporary move
  per pair, six transfers at best). D stands on A's goal, on the far side of the block from the
  robot's default start in the lower-left corner: a carry of A started before D is recognized ends
  blocked against it. The scenario of the livelock in which the executive retried that carry and
  its alternatives while exploration waited and never went to look.
field: {width: 3.6, height: 3.6}
cell: 0.05
robot: {radius: 0.2}
obstacles:
  - {x: 1.5, y: 1.5, width: 0.6, height: 0.6}   # the central block
objects:
  - id: A
    size: [0.4, 0.3]
    start: [0.95, 1.8, 0]
    goal: [2.65, 1.8, 3.141592653589793]
    holding: [-0.45, 0, 0]
  - id: B
    size: [0.4, 0.3]
    start: [1.8, 2.65, -1.5707963267948966]
    goal: [1.8, 0.95, 1.5707963267948966]
    holding: [-0.45, 0, 0]
  - id: C
    size: [0.4, 0.3]
    start: [1.8, 0.95, 1.5707963267948966]
    goal: [1.8, 2.65, -1.5707963267948966]
    holding: [-0.45, 0, 0]
  - id: D
    size: [0.4, 0.3]
    start: [2.65, 1.8, 3.141592653589793]
    goal: [0.95, 1.8, 0]
    holding: [-0.45, 0, 0]
