"""Facets of a critical region (``offline/facets.py``): the LP fallback keeps a facet given
as several near copies of one constraint (the same bound at several horizon steps, apart by
rounding), so the region does not grow past it; it agrees with qhull's facets."""

from __future__ import annotations

import numpy as np

from mca_server.offline import facets


def _square_with_near_copies() -> tuple[np.ndarray, np.ndarray]:
    """|t_1|, |t_2| ≤ 1, the top side t_2 ≤ 1 given four times, apart by ~1e-11 (above the
    exact-duplicate rounding, below any real difference)."""
    g = [[1.0, 0.0], [-1.0, 0.0], [0.0, -1.0]]
    w = [1.0, 1.0, 1.0]
    for k, dw in enumerate([0.0, 3e-11, -2e-11, 5e-11]):
        g.append([1e-12 * k, 1.0])
        w.append(1.0 + dw)
    return np.array(g), np.array(w)


def _inside(g: np.ndarray, w: np.ndarray, mask: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return np.all(pts @ g[mask].T <= w[mask] + 1e-9, axis=1)


def test_the_lp_fallback_keeps_a_side_given_as_near_copies() -> None:
    g, w = _square_with_near_copies()
    mask, centres = facets._facets_by_lp(g, w)
    assert mask[3:].any(), "every copy of the top side was dropped"
    assert not _inside(g, w, mask, np.array([[0.0, 1.5]]))[0], "the region grew past t_2 = 1"
    for j in np.flatnonzero(mask):
        assert abs(g[j] @ centres[j] - w[j]) < 1e-7, "a facet centre lies on its hyperplane"


def test_the_lp_fallback_and_qhull_give_the_same_region() -> None:
    rng = np.random.default_rng(7)
    g, w = _square_with_near_copies()
    # a few random cuts through the square, each given twice (the second a near copy)
    cuts = rng.normal(size=(4, 2))
    cuts /= np.linalg.norm(cuts, axis=1, keepdims=True)
    off = rng.uniform(0.4, 0.9, size=4)
    g = np.vstack([g, cuts, cuts + 1e-12])
    w = np.concatenate([w, off, off + 4e-11])
    keep = facets._distinct_rows(g, w)
    by_lp, _ = facets._facets_by_lp(g[keep], w[keep])
    by_hull = facets._facets_by_vertices(g[keep], w[keep], np.zeros(2))
    assert by_hull is not None
    pts = rng.uniform(-1.6, 1.6, size=(4000, 2))
    full = np.ones(len(keep), dtype=bool)
    want = _inside(g[keep], w[keep], full, pts)
    assert np.array_equal(_inside(g[keep], w[keep], by_lp, pts), want)
    assert np.array_equal(_inside(g[keep], w[keep], by_hull[0], pts), want)
