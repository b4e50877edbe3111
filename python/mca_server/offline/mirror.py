"""Mirror images in the mp-QP exploration (``docs/formulation.md`` §5, "Mirror images").

The cueing problems are symmetric about θ = 0: the scaled box is centred, f = 0, and the
constraint rows come in pairs (A, S, b)[π(i)] = (−A_i, −S_i, b_i) (the bounds |e| ≤ l).
Then z*(−t) = −z*(t): the region of the active set π(𝒜) is {−t : t in the region of 𝒜},
with the law y(t) = −y_𝒜(−t). The explorer registers the mirror of every region it finds
and does not explore it: stepping across its facets would find the mirrors of what the
steps across the original's facets find, so the regions known stay closed under adjacency.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mca_server.offline.mpqp_regions import Region, Scaled, hyperplane_keys

I64 = NDArray[np.int64]

#: Rows are each other's mirror when (A, S, b) and (−A, −S, b) agree to this (scaled units).
MIRROR_TOL = 1e-12
_KEY_DIGITS = 10  # rows are matched by their values rounded to this, then checked exactly


def mirror_permutation(s: Scaled) -> I64 | None:
    """π with (A_π(i), S_π(i), b_π(i)) = (−A_i, −S_i, b_i), if the scaled problem has one,
    its box is centred on 0 and f = 0; else None (no mirror images then)."""
    if np.abs(s.c).max(initial=0.0) > 0.0 or np.abs(s.f).max(initial=0.0) > MIRROR_TOL:
        return None
    rows = np.hstack([s.A, s.S, s.b[:, None]])
    keys: dict[tuple[float, ...], int] = {}
    for i, r in enumerate(np.round(rows, _KEY_DIGITS).tolist()):
        keys.setdefault(tuple(r), i)
    perm = np.empty(s.m, dtype=np.int64)
    for i in range(s.m):
        flipped = np.concatenate([-s.A[i], -s.S[i], s.b[i : i + 1]])
        j = keys.get(tuple(np.round(flipped, _KEY_DIGITS).tolist()))
        scale = max(1.0, float(np.abs(flipped).max()))
        if j is None or np.abs(rows[j] - flipped).max() > MIRROR_TOL * scale:
            return None
        perm[i] = j
    if not np.array_equal(perm[perm], np.arange(s.m)):
        return None
    return perm


class MirrorImages:
    """Which regions are registered mirror images, of which region, and how one is made."""

    def __init__(self, s: Scaled) -> None:
        self.rows = mirror_permutation(s)  # the row each row becomes (None: no symmetry)
        self.n = s.n
        self.of: dict[int, int] = {}  # mirror region -> the region it mirrors
        self.image: dict[int, int] = {}  # region -> its mirror, until the mirror is filled

    def active_set(self, active: tuple[int, ...]) -> tuple[int, ...] | None:
        """The mirrored active set π(𝒜), sorted (None if the problem has no symmetry)."""
        if self.rows is None:
            return None
        return tuple(sorted(int(self.rows[i]) for i in active))

    def register(self, mirror: int, orig: int) -> None:
        self.of[mirror] = orig
        self.image[orig] = mirror

    def fill(self, dst: Region, src: Region) -> None:
        """dst = −src: every row, vertex and centre negated, the law's offset too; the
        rows' kinds mapped by π (a box row i by its opposite bound, (i + n) mod 2n)."""
        perm, n = self.rows, self.n
        assert perm is not None
        facets = src.facets.copy()
        facets[:, :n] *= -1.0
        law = src.law.copy()
        law[:, n] *= -1.0
        dst.facets, dst.law = facets, law
        dst.vertices = None if src.vertices is None else -src.vertices
        dst.centre, dst.radius_t = -src.centre, src.radius_t
        dst.g_t, dst.w_t, dst.centres_t = -src.g_t, src.w_t.copy(), -src.centres_t
        dst.kinds = [
            [(k, (i + n) % (2 * n) if k == "b" else int(perm[i])) for k, i in rows]
            for rows in src.kinds
        ]
        dst.hkeys = hyperplane_keys(dst.g_t, dst.w_t)
