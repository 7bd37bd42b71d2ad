# Dense field of eight objects with obstacles.
name: dense8
description: >-
  Dense field of eight: the objects start packed in two rows (each back-row object stands on the
  holding pose of the one in front of it) and end packed in two columns under a shelf, the back
  row in the right column, the front row in the left one. The right column must be filled first
  (its holding poses are the left column's goals) but the front row must move first, so some
  objects go aside. Three obstacles (two pillars, the shelf) narrow the free space for temporary
  moves. Order restrictions at both ends and little room between: the medium-size test between the
  bays of six and ten.
field: {width: 4, height: 3}
cell: 0.05
robot: {radius: 0.2, start: [0.4, 2.6, 0]}
obstacles:
  - {x: 1.35, y: 2.15, width: 0.3, height: 0.3}   # pillar
  - {x: 0.5, y: 1.75, width: 0.3, height: 0.3}   # pillar
  - {x: 2.9, y: 2.4, width: 1.1, height: 0.1}   # shelf above the goal block
objects:
  - id: A
    size: [0.4, 0.3]
    start: [0.6, 0.75, 1.5707963267948966]
    goal: [3.1, 0.6, 0]
    holding: [-0.45, 0, 0]
  - id: B
    size: [0.4, 0.3]
    start: [1.1, 0.75, 1.5707963267948966]
    goal: [3.1, 1, 0]
    holding: [-0.45, 0, 0]
  - id: C
    size: [0.4, 0.3]
    start: [1.6, 0.75, 1.5707963267948966]
    goal: [3.1, 1.4, 0]
    holding: [-0.45, 0, 0]
  - id: D
    size: [0.4, 0.3]
    start: [2.1, 0.75, 1.5707963267948966]
    goal: [3.1, 1.8, 0]
    holding: [-0.45, 0, 0]
  - id: E
    size: [0.4, 0.3]
    start: [0.6, 1.2, 1.5707963267948966]
    goal: [3.55, 0.6, 0]
    holding: [-0.45, 0, 0]
  - id: F
    size: [0.4, 0.3]
    start: [1.1, 1.2, 1.5707963267948966]
    goal: [3.55, 1, 0]
    holding: [-0.45, 0, 0]
  - id: G
    size: [0.4, 0.3]
    start: [1.6, 1.2, 1.5707963267948966]
    goal: [3.55, 1.4, 0]
    holding: [-0.45, 0, 0]
  - id: H
    size: [0.4, 0.3]
    start: [2.1, 1.2, 1.5707963267948966]
    goal: [3.55, 1.8, 0]
    holding: [-0.45, 0, 0]
