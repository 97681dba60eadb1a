"""The reduced stiffness matrix as the lower triangle in CSC, followed through rebuilds.

CHOLMOD takes a CSC matrix with one entry per (row, col), while the assembly writes a COO pattern
with duplicates (:mod:`warp_paper.fem.pattern`). Sorting the pattern into CSC costs far more than a
step's solve, so it is done once (:class:`LowerMatrix`) and a rebuild's new pattern is followed
instead: the COO entries whose (row, col) is unchanged keep their CSC slot, a changed entry that
lands on an existing slot takes it, and one that lands on a pair the CSC does not hold (rows of the
DOFs a tear appended) is kept apart and multiplied from its COO triplet. Each step then sums the
values into the slots (one pass over the entries) and multiplies with the symmetric CSC.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..fem.pattern import StiffnessPattern

__all__ = ["LowerMatrix", "KEY"]

KEY = np.int64(1) << np.int64(32)
"""An entry (row, col) of the lower triangle is keyed col * KEY + row: keys sort column-major."""


def _entry_keys(rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """The keys of the entries (rows, cols)."""
    return cols.astype(np.int64) * KEY + rows


class LowerMatrix:
    """Lower-triangle CSC of K_ff with a slot for every COO entry of the followed pattern.

    size: DOFs the CSC spans. indptr, indices: its structure (sorted rows). slot: (nnz_coo,)
    the CSC slot of each COO entry, or ``slots`` (one past the last) for the entries kept apart,
    whose indices are ``apart``. No copy of the pattern's rows and cols is held (a pattern's
    buffers are reused by its successor, StiffnessPattern.updated): an entry's (row, col) is its
    slot's key, or for an entry kept apart its own key, so that the followed pattern costs the
    slots alone (8 bytes an entry, with spare room for the entries rebuilds append).
    """

    COMPARE_CHUNK = 1 << 22
    """Entries compared at a time when a pattern that is not the followed one's successor comes."""

    def __init__(self, pattern: StiffnessPattern):
        m = pattern.nnz
        key = _entry_keys(pattern.rows, pattern.cols)
        order = np.argsort(key, kind="stable")
        ordered = key[order]
        del key  # the temporaries of the sort are the pattern's largest: one at a time where it can
        first = np.empty(m, dtype=bool)
        first[:1] = True
        np.not_equal(ordered[1:], ordered[:-1], out=first[1:])
        rank = np.cumsum(first)
        rank -= 1
        # The slots, a view of a buffer with spare room for the entries the rebuilds append (a
        # rebuild then writes only what it changed or appended)
        self._buffer = np.empty(max(16, m * 5 // 4), dtype=np.int64)
        self.slot = self._buffer[:m]
        self.slot[order] = rank
        del order, rank
        self.apart = np.zeros(0, dtype=np.int64)
        self._apart_keys = np.zeros(0, dtype=np.int64)  # the key of each entry kept apart
        self.followed = pattern.serial  # the serial of the pattern followed last
        self._structure(ordered[first], pattern.free_count)

    def _take(self, m: int) -> None:
        """Hold m entries: the slot buffer grown by half when too small (its entries kept), the
        first m viewed; the slots of the entries past the old count are for the caller to write."""
        if self._buffer.shape[0] < m:
            bigger = np.empty(max(m, self._buffer.shape[0] * 3 // 2), dtype=np.int64)
            bigger[: self.slot.shape[0]] = self.slot
            self._buffer = bigger
        self.slot = self._buffer[:m]

    def _structure(self, keys: np.ndarray, n: int) -> None:
        """CSC structure of the sorted unique ``keys`` over ``n`` columns."""
        self._keys, self.size, self.slots = keys, n, int(keys.size)
        self.indices = (keys % KEY).astype(np.int32)
        self.indptr = np.zeros(n + 1, dtype=np.int32)
        np.cumsum(np.bincount((keys // KEY).astype(np.int64), minlength=n), out=self.indptr[1:])
        self._diagonal = self.indptr[:-1].astype(np.int64)  # each column's first row is its own

    def _keys_of(self, at: np.ndarray) -> np.ndarray:
        """The (col, row) key each of the entries ``at`` has in the followed pattern."""
        slot = self.slot[at]
        held = slot < self.slots
        key = np.empty(slot.shape[0], dtype=np.int64)
        key[held] = self._keys[slot[held]]
        if not held.all():
            key[~held] = self._apart_keys[np.searchsorted(self.apart, at[~held])]
        return key

    def merge(self, n: int) -> None:
        """Give the entries kept apart slots of their own, for a CSC over ``n`` DOFs: a merge of
        their few keys into the sorted ones, and one pass to renumber the slots."""
        if not self.apart.size and n == self.size:
            return
        apart_key = self._apart_keys
        added = np.unique(apart_key)  # none is in _keys: that is why they were kept apart
        keys = np.insert(self._keys, np.searchsorted(self._keys, added), added)
        renumber = np.searchsorted(keys, self._keys)
        held = self.slot < self.slots
        self.slot[held] = renumber[self.slot[held]]
        self.slot[self.apart] = np.searchsorted(keys, apart_key)
        self.apart, self._apart_keys = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        self._structure(keys, n)

    def follow(self, pattern: StiffnessPattern) -> None:
        """Take ``pattern``, a rebuild's successor (entries changed or appended, DOFs appended).
        ValueError for one that is not (fewer entries or DOFs, or most entries renumbered, as
        after a piece left the solve): build a new LowerMatrix for it.

        The pattern followed last costs nothing, and its direct successor (``pattern.parent``)
        only the entries it rewrote; any other pattern is compared entry by entry."""
        if pattern.serial == self.followed:
            return
        m_old, m = self.slot.shape[0], pattern.nnz
        if m < m_old or pattern.free_count < self.size:
            raise ValueError("the pattern is no successor of the followed one; build a new LowerMatrix")
        rows, cols = pattern.rows, pattern.cols
        if pattern.parent == self.followed:  # made by updated(), which records what it rewrote
            changed = self._changed(pattern.rewritten, rows, cols)
        else:
            step = self.COMPARE_CHUNK
            changed = np.concatenate([np.zeros(0, dtype=np.int64)] + [
                self._changed(np.arange(a, min(a + step, m_old)), rows, cols) for a in range(0, m_old, step)])
        if changed.size > m_old // 4:
            raise ValueError("most entries of the pattern changed; build a new LowerMatrix")
        changed = np.concatenate([changed, np.arange(m_old, m)])
        self.followed = pattern.serial
        if changed.size == 0:
            return
        if m > m_old:
            self._take(m)
        key = _entry_keys(rows[changed], cols[changed])
        at = np.minimum(np.searchsorted(self._keys, key), self.slots - 1)
        held = self._keys[at] == key
        self.slot[changed] = np.where(held, at, self.slots)
        # Kept apart: those that were and did not change, and the changed ones without a slot
        # (sorted, as np.flatnonzero(self.slot == self.slots) over every entry would give them)
        kept = ~np.isin(self.apart, changed)
        apart = np.concatenate([self.apart[kept], changed[~held]])
        order = np.argsort(apart, kind="stable")
        self.apart = apart[order]
        self._apart_keys = np.concatenate([self._apart_keys[kept], key[~held]])[order]

    def _changed(self, at: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """The entries of ``at`` whose (row, col) in ``rows``, ``cols`` is not the followed one's."""
        at = np.asarray(at, dtype=np.int64)
        return at[self._keys_of(at) != _entry_keys(rows[at], cols[at])]

    @property
    def keys(self) -> np.ndarray:
        """The CSC's sorted (col, row) keys (col * KEY + row), one per slot: an array replaced, never
        changed, when the structure changes (a factor made of the CSC may hold it)."""
        return self._keys

    @property
    def apart_count(self) -> int:
        return int(self.apart.size)

    def csc(self, values: np.ndarray, size: int | None = None, spare_diagonal: float | None = None):
        """The lower CSC with ``values`` summed into their slots, of ``size`` DOFs (>= self.size:
        the columns past self.size are empty, or hold ``spare_diagonal`` on their diagonal)."""
        n = self.size if size is None else size
        data = np.bincount(self.slot, weights=values, minlength=self.slots + 1)[: self.slots]
        indptr, indices = self.indptr, self.indices
        if n > self.size:
            extra = n - self.size
            if spare_diagonal is None:
                indptr = np.concatenate([indptr, np.full(extra, indptr[-1], dtype=np.int32)])
            else:
                indptr = np.concatenate([indptr, indptr[-1] + np.arange(1, extra + 1, dtype=np.int32)])
                indices = np.concatenate([indices, np.arange(self.size, n, dtype=np.int32)])
                data = np.concatenate([data, np.full(extra, spare_diagonal)])
        return sp.csc_matrix((data, indices, indptr), shape=(n, n))

    def product(self, values: np.ndarray, n: int):
        """x -> K_ff x for the followed pattern's ``values``, with n = its free count."""
        lower = self.csc(values, max(n, self.size))
        diagonal = np.zeros(lower.shape[0])
        diagonal[: self.size] = lower.data[self._diagonal]
        upper = lower.T
        apart = self.apart
        r, c, v = self._apart_keys % KEY, self._apart_keys // KEY, values[apart]
        off = r != c

        def multiply(x):
            xp = x if lower.shape[0] == n else np.concatenate([x, np.zeros(lower.shape[0] - n)])
            y = lower @ xp + upper @ xp - diagonal * xp
            if apart.size:
                y += np.bincount(r, weights=v * xp[c], minlength=y.size)
                y += np.bincount(c[off], weights=v[off] * xp[r[off]], minlength=y.size)
            return y[:n]

        return multiply
