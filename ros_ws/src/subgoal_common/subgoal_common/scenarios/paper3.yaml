# Three objects with real order restrictions, in the spirit of the paper's Figs. 1 and 4.
# The goals lie one behind the other in a dead-end bay (top right): A must be placed
# first (deepest), then B, then C. At the start the objects stand in a row, each one on
# the holding pose of the next: B must be moved before A can be lifted, and C before B,
# so temporary moves are needed and the order matters.
name: paper3
description: >-
  Three objects with real order restrictions, in the spirit of the paper's Figs. 1 and 4: the goals
  lie one behind the other in a dead-end bay (A deepest, then B, then C), and at the start each object
  stands on the holding pose of the next, so temporary moves are needed and the order matters. The
  scenario of the paper's Table II experiment (`make experiment`).
field: {width: 3.0, height: 2.0}
cell: 0.05
robot: {radius: 0.2, start: [0.3, 1.5, 0.0]}
obstacles:
  - {x: 1.4, y: 1.25, width: 1.6, height: 0.1}     # the bay's lower wall, open to the left
objects:
  - id: A
    size: [0.4, 0.3]
    start: [1.65, 0.5, 0.0]
    goal: [2.75, 1.675, 0.0]
    holding: [-0.45, 0.0, 0.0]
  - id: B
    size: [0.4, 0.3]
    start: [1.2, 0.5, 0.0]
    goal: [2.25, 1.675, 0.0]
    holding: [-0.45, 0.0, 0.0]
  - id: C
    size: [0.4, 0.3]
    start: [0.75, 0.5, 0.0]
    goal: [1.75, 1.675, 0.0]
    holding: [-0.45, 0.0, 0.0]
