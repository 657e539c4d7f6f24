"""All analyses of a pile at once: the sphere pairs searched once, the figures gathered into one
JSON-serialisable dict (`summarize`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import TOLERANCES
from ..neighbours import near_pairs
from ..packing import Packing
from .orientation import Orientation, orientation_order
from .packing_fraction import BulkPhi, bulk_phi, phi_profile, sphere_volume_weights
from .pairs import Contacts, OverlapAudit, audit_from, contacts_from
from .surface import MAX_COLUMNS, HeightMap, height_map


def _json_value(value):
    """``value`` with every nan (also inside lists) replaced by None."""
    if isinstance(value, list):
        return [_json_value(v) for v in value]
    return None if isinstance(value, float) and math.isnan(value) else value


@dataclass(frozen=True)
class Analysis:
    """All analyses of one packing, computed once (the sphere pairs are searched once)."""

    packing: Packing
    bulk: BulkPhi
    profile: tuple[np.ndarray, np.ndarray]
    contacts: Contacts
    orientation: Orientation
    surface: HeightMap
    overlaps: OverlapAudit
    weights: np.ndarray | None = None  # per-sphere volume weights (`sphere_volume_weights`)

    def summary(self) -> dict:
        """The figures as a JSON-serialisable dict; nan values become None (``null``)."""
        packing = self.packing
        lx, ly = packing.box
        height = packing.filling_height()
        weights = np.ones(packing.n_spheres) if self.weights is None else self.weights
        volume = float((4.0 / 3.0 * np.pi * packing.radii**3 * weights).sum())
        figures = {
            "particles": packing.n_particles,
            "spheres": packing.n_spheres,
            "box": [lx, ly],
            "filling_height": height,
            "phi_total": volume / (lx * ly * height) if height > 0 else math.nan,
            "particle_size": self.bulk.particle_size,
            "bulk_phi": self.bulk.value,
            "bulk_phi_error": self.bulk.error,
            "bulk_slab": [self.bulk.lower, self.bulk.upper],
            "bulk_blocks": self.bulk.blocks,
            "bulk_phi_note": self.bulk.reason,
            "mean_contacts": self.contacts.mean_contacts,
            "contact_distribution": self.contacts.distribution.tolist(),
            "floor_fraction": self.contacts.floor_fraction,
            "mean_neighbours": self.contacts.mean_neighbours,
            "orientation_s2": self.orientation.s2,
            "orientation_note": self.orientation.reason,
            "surface_mean": self.surface.mean,
            "surface_roughness": self.surface.roughness,
            "overlaps": self.overlaps.count,
            "below_floor": len(self.overlaps.below_floor),
            "worst_overlap": self.overlaps.worst,
            "pair_search_note": self.overlaps.note,
        }
        return {key: _json_value(value) for key, value in figures.items()}


def analyse(packing: Packing, particle_size: float | None = None) -> Analysis:
    """Run every analysis with the project's tolerances (contact gap, overlap tolerance).

    The height map samples columns about one sphere radius wide (at most `MAX_COLUMNS` of them).
    """
    gap, tolerance = TOLERANCES.eps_contact, TOLERANCES.overlap
    near = near_pairs(packing, max(gap, -tolerance), -tolerance)
    weights = sphere_volume_weights(packing, near)
    r_max = float(packing.radii.max()) if packing.n_spheres else 1.0
    nx, ny = (max(1.0, min(side / r_max, MAX_COLUMNS)) for side in packing.box)
    shrink = max(1.0, math.sqrt(nx * ny / MAX_COLUMNS))
    bins = (max(1, round(nx / shrink)), max(1, round(ny / shrink)))
    return Analysis(
        packing=packing,
        bulk=bulk_phi(packing, particle_size, weights=weights),
        profile=phi_profile(packing, weights=weights),
        contacts=contacts_from(packing, near, gap),
        orientation=orientation_order(packing),
        surface=height_map(packing, bins),
        overlaps=audit_from(packing, near, tolerance),
        weights=weights,
    )


def summarize(packing: Packing, per_particle_size: float | None = None) -> dict:
    """The pile's figures (see `Analysis.summary`); ``per_particle_size`` overrides the particle
    size that sets the bulk slab (default: the particle diameter)."""
    return analyse(packing, per_particle_size).summary()
