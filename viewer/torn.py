"""Torn-edge strips and their mask texture for the renderer (docs/method.md section 8).

The geometry is :func:`warp_paper.texture.crack_geometry.crack_strips` (mitred strips straddling each
crack side; the crack polylines are chained once per change of the cracks and only moved to each
snapshot's positions) and the mask is :class:`warp_paper.texture.atlas.TornEdgeAtlas` (turbulence
coverage that both sides of a crack share). This module only hands their arrays to the renderer
as a :class:`TornEdges`, which a test can also build by hand.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Optional

import numpy as np

from warp_paper.texture.atlas import TornEdgeAtlas, TornEdgeStyle
from warp_paper.texture.crack_geometry import crack_polylines, strip_mesh
from warp_paper.viewer.snapshot import SceneSnapshot

__all__ = ["TornEdges", "TornEdgeBuilder"]

_mask_versions = itertools.count(1)


@dataclass(frozen=True)
class TornEdges:
    """What the torn-edge pass draws.

    vertex_position: (V, 2) float32 [m]. vertex_texcoord: (V, 2) float32 mask coordinates in
    [0, 1] (GL convention: row 0 of ``mask`` is at t = 0). tri_vertices: (T, 3) int32.
    erase_tri_count: the first this many triangles lie over their own paper and scale its
    coverage by the mask; the rest lie in the gap and add the mask's coverage.
    mask: (H, W) float32 paper coverage in [0, 1]. mask_version: changes whenever ``mask`` does.
    mask_base, mask_rects: the mask of version mask_base (same shape) differs from this one only
    in the (row0, row1, col0, col1) rectangles mask_rects, so a renderer holding that version
    rewrites just them; mask_base None: the mask is new as a whole.
    """

    vertex_position: np.ndarray
    vertex_texcoord: np.ndarray
    tri_vertices: np.ndarray
    erase_tri_count: int
    mask: np.ndarray
    mask_version: int
    mask_base: Optional[int] = None
    mask_rects: tuple = ()


class TornEdgeBuilder:
    """Keeps the mask atlas of one simulation's cracks up to date and builds the strips of each
    snapshot. texel_world_size [m]: set it to the world size of a screen pixel. octaves: the
    profile's turbulence octaves n (None: as many as the texel resolves). backend: noise backend
    (None: OpenCL when available, else NumPy)."""

    def __init__(self, texel_world_size: float, octaves: Optional[int] = None, seed: int = 0, backend=None):
        self.seed = int(seed)
        self.backend = backend
        self._octaves = octaves
        # The crack polylines, chained once per CrackEdges object (a fracture event) and only
        # moved to each snapshot's positions after that.
        self._chained = None
        self._polylines = None
        self.set_texel_world_size(texel_world_size)

    @property
    def octaves(self) -> int:
        """The profile octaves in use."""
        return self.style.mask_spec.profile.octaves

    @property
    def texel_world_size(self) -> float:
        return self.style.texel_world_size

    def set_octaves(self, octaves: Optional[int]) -> None:
        """Change n (None: as many as the texel resolves); the atlas is recomputed."""
        if octaves is not None and not (isinstance(octaves, int) and 1 <= octaves <= 16):
            raise ValueError(f"torn-edge octaves must be an integer in [1, 16], got {octaves!r}")
        self._octaves = octaves
        self._restyle(self.texel_world_size)

    def set_texel_world_size(self, texel_world_size: float) -> None:
        """Change the texel size (after a zoom, to keep a texel about a pixel); the atlas is recomputed."""
        self._restyle(float(texel_world_size))

    def _restyle(self, texel_world_size: float) -> None:
        self.style = TornEdgeStyle(texel_world_size=texel_world_size, octaves=self._octaves, seed=self.seed)
        self.atlas = TornEdgeAtlas(self.style, self.backend)
        self.backend = self.atlas.backend
        self._cracks = None
        self._version = next(_mask_versions)
        self._base, self._rects = None, ()

    def build(self, snap: SceneSnapshot) -> Optional[TornEdges]:
        """The strips of the snapshot's cracks at its drawn positions, or None without a crack.

        The atlas depends only on (crack id, material arc length), so after a reset a new crack
        with a reused id reads columns that are still correct.
        """
        cracks = snap.crack_edges
        if cracks.count == 0:
            return None
        if cracks is not self._cracks:
            self._update_atlas(cracks)
        if cracks is not self._chained:
            self._polylines = crack_polylines(cracks, snap.node_position)
            self._chained = cracks
        half = self.style.half_width
        strips = strip_mesh(self._polylines.at(snap.node_position), half, half)
        return TornEdges(strips.vertex_position.astype(np.float32), self.atlas.texcoord(strips).astype(np.float32),
                         strips.tri_vertices, strips.erase_tri_count, self.atlas.mask, self._version,
                         self._base, self._rects)

    def _update_atlas(self, cracks) -> None:
        """Compute the mask's new columns. A new version records the rectangles rewritten, or
        none when more changed: the mask's shape (a new crack, a wider atlas) or where a crack's
        columns start (a crack re-centred in its slot, the rest of which is cleared)."""
        shape, origin = self.atlas.mask.shape, self.atlas.origin.copy()
        rects = self.atlas.update(cracks)
        self._cracks = cracks
        if not rects:
            return
        in_place = self.atlas.mask.shape == shape and np.array_equal(self.atlas.origin, origin)
        self._base = self._version if in_place else None
        self._rects = tuple((r.row0, r.row1, r.col0, r.col1) for r in rects) if in_place else ()
        self._version = next(_mask_versions)
