"""Analysis of a finished pile: packing fraction, contacts, orientation, surface, overlaps.

Everything works on a `Packing` (periodic in x and y with the minimum image, floor at z = 0) and
is vectorised with numpy, with two small numba kernels (the close sphere pairs,
`sdbd.neighbours.near_pairs`, and the extent of each particle). By concern:

* `packing_fraction`: φ(z) (`phi_profile`), the bulk value with its error (`bulk_phi`), the
  particle diameter that sets the bulk slab, the volume weights of overlapping clusters;
* `pairs`: what the close sphere pairs say: `contacts` (between particles, with the floor) and
  the `overlap_audit`;
* `orientation`: the order of the particles' long axes (`orientation_order`);
* `surface`: the top surface and its roughness (`height_map`);
* `summary`: every analysis at once (`analyse`, the sphere pairs searched once) and the figures
  the reference reports (see ``shared/reference/README.md``: bulk packing fraction, filling
  height, contacts, floor contacts) as one JSON-serialisable dict (`summarize`).
"""

from .orientation import AXIS_GAP, ORIENTATION_BINS, Orientation, orientation_order
from .packing_fraction import (
    EXACT_EXTENT_SPHERES,
    MAX_BINS,
    UNION_CELLS,
    BulkPhi,
    bulk_phi,
    particle_diameter,
    phi_profile,
    sphere_volume_weights,
)
from .pairs import Contacts, OverlapAudit, contacts, overlap_audit
from .summary import Analysis, analyse, summarize
from .surface import MAX_COLUMNS, HeightMap, height_map

__all__ = [
    "AXIS_GAP", "EXACT_EXTENT_SPHERES", "MAX_BINS", "MAX_COLUMNS", "ORIENTATION_BINS", "UNION_CELLS",
    "Analysis", "BulkPhi", "Contacts", "HeightMap", "Orientation", "OverlapAudit", "analyse", "bulk_phi",
    "contacts", "height_map", "orientation_order", "overlap_audit", "particle_diameter", "phi_profile",
    "sphere_volume_weights", "summarize",
]
