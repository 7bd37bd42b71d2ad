# Deep alcove: A, B, C stand one behind the other in a corridor open to the left (A deepest);
# each stands on the holding pose of the one behind it. Goal: the same three places, order reversed.
name: alcove3
description: >-
  Deep alcove: three square objects parked one behind the other in a dead-end corridor 0.6 m wide
  along the top wall must end in the reverse order (the deepest one at the mouth). Every object
  has to leave the corridor and come back in a fixed order (at least six transfers): random trial
  and error practically never finds that sequence, a planner must.
field: {width: 3.2, height: 2.2}
cell: 0.05
robot: {radius: 0.2, start: [0.4, 0.4, 0]}
obstacles:
  - {x: 1.2, y: 1.5, width: 2, height: 0.1}   # the corridor's lower wall, open to the left
objects:
  - id: A
    size: [0.3, 0.3]
    start: [2.95, 1.9, 0]
    goal: [2.15, 1.9, 0]
    holding: [-0.4, 0, 0]
  - id: B
    size: [0.3, 0.3]
    start: [2.55, 1.9, 0]
    goal: [2.55, 1.9, 0]
    holding: [-0.4, 0, 0]
  - id: C
    size: [0.3, 0.3]
    start: [2.15, 1.9, 0]
    goal: [2.95, 1.9, 0]
    holding: [-0.4, 0, 0]
