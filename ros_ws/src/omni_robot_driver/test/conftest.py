"""The shared simulator fixtures (tests/support/sim_fixtures.py) for this package's unit tests."""
from sim_fixtures import field3, make_world, open_field, open_scenario

__all__ = ["field3", "make_world", "open_field", "open_scenario"]
