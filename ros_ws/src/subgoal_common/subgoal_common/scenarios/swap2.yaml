# Swap of two objects: each one's goal is the other's start.
name: swap2
description: >-
  Swap of two: A and B exchange their places in an open field (same headings). Each goal is
  occupied by the other object, so one temporary move is unavoidable (three transfers at best).
  The smallest permutation: it shows what the paper's use of a series costs where the order
  restriction is a cycle, not a depth order.
field: {width: 3, height: 2}
cell: 0.05
robot: {radius: 0.2, start: [0.4, 0.4, 0]}
objects:
  - id: A
    size: [0.4, 0.3]
    start: [1, 1, 0]
    goal: [2.1, 1, 0]
    holding: [-0.45, 0, 0]
  - id: B
    size: [0.4, 0.3]
    start: [2.1, 1, 0]
    goal: [1, 1, 0]
    holding: [-0.45, 0, 0]
