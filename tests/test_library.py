"""The drive library: reproducible from its seed, split into tuning and test sets of the
same kinds, every drive a vehicle-model drive of the documented character."""

from __future__ import annotations

import numpy as np
import pytest

from mca_server.drives import library
from mca_server.errors import McaError


def test_sets_have_the_same_kinds_and_different_drives() -> None:
    assert library.names("tune") == [f"tune:{k}" for k in library.KINDS]
    assert library.names("test") == [f"test:{k}" for k in library.KINDS]
    for kind in ("braking_stop", "launch", "highway_lc"):
        a, b = library.drive(f"tune:{kind}"), library.drive(f"test:{kind}")
        assert a.shape != b.shape or not np.array_equal(a, b), kind


def test_drives_are_reproducible_from_the_seed() -> None:
    a = library.drive("test:braking_stop", seed=5)
    b = library._built.__wrapped__("test:braking_stop", 5)  # a fresh build, not the cache
    assert np.array_equal(a, b)
    c = library.drive("test:braking_stop", seed=6)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_drives_have_their_documented_character() -> None:
    urban = library.drive("tune:urban")
    assert urban.shape[1] == 7 and np.all(np.isfinite(urban))
    assert urban[-1, 0] >= 90.0
    assert np.abs(urban[:, 2]).max() < 3.5  # gentle: no hard cornering
    assert np.sqrt(np.mean(urban[:, 1] ** 2)) > 0.2  # many small speed changes
    stop = library.drive("tune:braking_stop")
    assert stop[:, 1].min() < -1.5 and abs(stop[-1, 1]) < 0.05  # brakes, ends at rest
    launch = library.drive("test:launch")
    assert launch[:, 1].max() > 1.2


def test_expand_sets_and_single_names() -> None:
    got = library.expand(["@test", "tune:launch", "step_accel"])
    labels = [label for label, _ in got]
    assert labels == [*library.names("test"), "tune:launch", "step_accel"]
    with pytest.raises(McaError, match="unknown library drive"):
        library.drive("test:nope")
