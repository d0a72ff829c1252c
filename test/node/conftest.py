"""Fixtures of the node tests: each module talks to its nodes on a ROS domain of its own."""

import pytest

from node_harness import RosHarness, module_domain_id


@pytest.fixture(scope="module")
def ros(request):
    """A RosHarness on the module's own domain."""
    harness = RosHarness(module_domain_id(request.module.__name__))
    yield harness
    harness.close()
