"""Assertion rewriting for the shared test helpers, so their failures show the values compared."""
import pytest

pytest.register_assert_rewrite("demo_support")
