"""Fixtures shared by every test: an isolated ROS domain, node processes killed by pid."""
import os

import pytest
from hypothesis import settings

from zmp_mm_control.launch import DomainLease, ProcessGraph

# Property tests draw the same examples in every run, so that a run passes or fails on the
# code, not on the draw (a counterexample an exploring run finds becomes a case of its own, as
# in test/core/test_trajectory.py). HYPOTHESIS_PROFILE=explore draws afresh.
settings.register_profile('deterministic', derandomize=True)
settings.register_profile('explore', derandomize=False)
settings.load_profile(os.environ.get('HYPOTHESIS_PROFILE', 'deterministic'))


@pytest.fixture
def ros_domain(monkeypatch):
    """A ROS domain id no other test on this machine holds; localhost-only discovery."""
    lease = DomainLease()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(lease.domain_id))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    yield lease.domain_id
    lease.release()


@pytest.fixture
def graph(ros_domain, tmp_path):
    """Start node processes with ``graph.start('plant', params={...})``; all killed at the end."""
    g = ProcessGraph(ros_domain, tmp_path / 'logs')
    yield g
    g.stop(timeout=3.0)


@pytest.fixture
def probe(ros_domain):
    """An rclpy node in the test process on the test's domain (see zmp_mm_control.testing)."""
    from zmp_mm_control.testing import RosProbe
    p = RosProbe(ros_domain, name=f'test_probe_{os.getpid()}')
    yield p
    p.close()
