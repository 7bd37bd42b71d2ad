"""Exploration of a known static map for unknown objects (no ROS).

The robot drives a tour through grid points whose sensing circles cover the free field
(`planner`), keeps track of which free cells have been within sensing range of its path
(`coverage`), interrupts the tour to approach reflector candidates (`approach`), and returns
to its start when the field is covered. `mission.Explorer` is the event-driven state machine
the `explorer` node (`subgoal_planner.nodes.explorer`) wraps.
"""
