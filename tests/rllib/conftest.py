"""The RLlib tests: they need ray[rllib] 2.61 (which pins gymnasium 1.2.2), so they run in a venv of their own
(`.ci/run`, docs/rllib.md) as ``python -m pytest -q tests/rllib``; tests/conftest.py keeps the main run from
collecting them."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def ray_cluster():
    """A local Ray cluster of 2 CPUs for the session (the machine's cores are shared), shut down at the end."""
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()
