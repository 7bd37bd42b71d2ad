# Dead-end bay of 12 objects (paper3 scaled up).
name: bay12
description: >-
  Dead-end bay of twelve: the goals lie one behind the other in a bay along the top wall, open to
  the left, so the objects must be placed deepest first (A, B, C, ...). At the start they stand in
  a row, each on the holding pose of the next, so all but A go aside first. paper3 with 12
  objects: the scale series of benchmarks/bench_scale.py (N = 2 .. 12), where the cost of trial
  and error grows fastest with N.
field: {width: 7.5, height: 2.6}
cell: 0.05
robot: {radius: 0.2, start: [0.3, 1.5, 0]}
obstacles:
  - {x: 1.4, y: 1.85, width: 6.1, height: 0.1}   # the bay's lower wall, open to the left
objects:
  - id: A
    size: [0.4, 0.3]
    start: [5.7, 0.5, 0]
    goal: [7.25, 2.275, 0]
    holding: [-0.45, 0, 0]
  - id: B
    size: [0.4, 0.3]
    start: [5.25, 0.5, 0]
    goal: [6.75, 2.275, 0]
    holding: [-0.45, 0, 0]
  - id: C
    size: [0.4, 0.3]
    start: [4.8, 0.5, 0]
    goal: [6.25, 2.275, 0]
    holding: [-0.45, 0, 0]
  - id: D
    size: [0.4, 0.3]
    start: [4.35, 0.5, 0]
    goal: [5.75, 2.275, 0]
    holding: [-0.45, 0, 0]
  - id: E
    size: [0.4, 0.3]
    start: [3.9, 0.5, 0]
    goal: [5.25, 2.275, 0]
    holding: [-0.45, 0, 0]
  - id: F
    size: [0.4, 0.3]
    start: [3.45, 0.5, 0]
    goal: [4.75, 2.275, 0]
    holding: [-0.45, 0, 0]
  - id: G
    size: [0.4, 0.3]
    start: [3, 0.5, 0]
    goal: [4.25, 2.275, 0]
    holding: [-0.45, 0, 0]
  - id: H
    size: [0.4, 0.3]
    start: [2.55, 0.5, 0]
    goal: [3.75, 2.275, 0]
    holding: [-0.45, 0, 0]
  - id: I
    size: [0.4, 0.3]
    start: [2.1, 0.5, 0]
    goal: [3.25, 2.275, 0]
    holding: [-0.45, 0, 0]
  - id: J
    size: [0.4, 0.3]
    start: [1.65, 0.5, 0]
    goal: [2.75, 2.275, 0]
    holding: [-0.45, 0, 0]
  - id: K
    size: [0.4, 0.3]
    start: [1.2, 0.5, 0]
    goal: [2.25, 2.275, 0]
    holding: [-0.45, 0, 0]
  - id: L
    size: [0.4, 0.3]
    start: [0.75, 0.5, 0]
    goal: [1.75, 2.275, 0]
    holding: [-0.45, 0, 0]
