# Dead-end corridor of four: the objects in a row inside it, each to go to another's place.
name: corridor4
description: >-
  A corridor closed at its right end, open to the left, with four objects in a row inside it; the
  goals reverse the row (A and D, B and C change places), so every object leaves the corridor and
  comes back, deepest goal first (eight transfers). From outside only the object at the mouth (D)
  can be seen: the others stand behind it, out of sight, and exploration ends with the corridor's
  far part not sensed from any reachable position. The executive must move the object at the
  mouth aside so that exploration can look, one object after the other.
field: {width: 4.5, height: 2.6}
cell: 0.05
robot: {radius: 0.2, start: [0.4, 0.6, 0]}
obstacles:
  - {x: 2.3, y: 1.85, width: 2.2, height: 0.1}   # the corridor's lower wall, open to the left
objects:
  - id: A
    size: [0.4, 0.3]
    start: [4.25, 2.275, 0]
    goal: [2.75, 2.275, 0]
    holding: [-0.45, 0, 0]
  - id: B
    size: [0.4, 0.3]
    start: [3.75, 2.275, 0]
    goal: [3.25, 2.275, 0]
    holding: [-0.45, 0, 0]
  - id: C
    size: [0.4, 0.3]
    start: [3.25, 2.275, 0]
    goal: [3.75, 2.275, 0]
    holding: [-0.45, 0, 0]
  - id: D
    size: [0.4, 0.3]
    start: [2.75, 2.275, 0]
    goal: [4.25, 2.275, 0]
    holding: [-0.45, 0, 0]
