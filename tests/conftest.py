"""Suite-wide set-up: a private table cache, seeded property tests, the timing marker.

- Every test session builds its tables into a temporary ``$MCA_CACHE_DIR`` (servers started
  by tests inherit it), never into the user's ``~/.cache/mca``: a stale or foreign table
  there cannot make a test pass or fail.
- Hypothesis runs derandomized (the same examples every run) with no example database;
  ``HYPOTHESIS_PROFILE=fuzz`` (``make fuzz``) runs many more examples, still seeded, and
  fails an example that runs longer than 20 s (a hang: issue 13's bound).
- ``-m timing`` runs the tests with tight wall-clock thresholds, which the default gate
  leaves out (``pyproject.toml`` addopts): they need a quiet machine (``make test-timing``).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from datetime import timedelta

import pytest
from hypothesis import HealthCheck, settings

# No per-example deadline in the suite: it is a wall-clock threshold, which a loaded 2-core
# machine breaks; the fuzz profile allows 20 s, far beyond any load seen, to catch hangs.
settings.register_profile(
    "default",
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "fuzz",
    derandomize=True,
    database=None,
    deadline=timedelta(seconds=20),
    max_examples=20_000,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

_CACHE = tempfile.mkdtemp(prefix="mca-test-cache-")
os.environ["MCA_CACHE_DIR"] = _CACHE


@pytest.fixture(scope="session", autouse=True)
def _private_table_cache() -> Iterator[str]:
    yield _CACHE
    shutil.rmtree(_CACHE, ignore_errors=True)
