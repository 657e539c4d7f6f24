"""Per-species figures of a mixture's pile: counts, volume fractions, and the composition against
height (the segregation profile).

A particle's volume is its spheres' summed volume when they do not overlap, else the sampled volume
of their union (`sdbd.analysis.sphere_volume_weights`); its height is the volume-weighted mean
height of its spheres. The profile counts particles by the height of
their centres in slabs about one particle diameter thick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .analysis import contacts, particle_diameter, sphere_volume_weights
from .errors import ConfigError
from .packing import Packing


@dataclass(frozen=True)
class SpeciesFigures:
    """Figures of each species (arrays indexed by species) and the segregation profile.

    ``composition[b, s]`` is the number fraction of species s among the particles whose heights
    lie in the slab ``[edges[b], edges[b+1])`` (nan for an empty slab); ``counts_by_height[b, s]``
    the counts."""

    names: tuple[str, ...]
    counts: np.ndarray
    number_fractions: np.ndarray
    volume_fractions: np.ndarray
    mean_contacts: np.ndarray
    mean_height: np.ndarray
    edges: np.ndarray
    counts_by_height: np.ndarray
    composition: np.ndarray

    def summary(self) -> dict:
        """JSON-serialisable figures (nan as None)."""

        def clean(values):
            return [None if isinstance(v, float) and math.isnan(v) else v for v in values]

        return {
            "species": [
                {
                    "name": name,
                    "count": int(self.counts[s]),
                    "number_fraction": float(self.number_fractions[s]),
                    "volume_fraction": float(self.volume_fractions[s]),
                    "mean_contacts": clean([float(self.mean_contacts[s])])[0],
                    "mean_height": clean([float(self.mean_height[s])])[0],
                }
                for s, name in enumerate(self.names)
            ],
            "segregation_edges": self.edges.tolist(),
            "segregation_composition": [clean(row.tolist()) for row in self.composition],
        }


def particle_volumes_and_heights(packing: Packing) -> tuple[np.ndarray, np.ndarray]:
    """(P,) volume (of the union of its spheres) and (P,) height of each deposited particle."""
    deposited = packing.particle >= 0
    particle = packing.particle[deposited]
    sphere_volumes = (4.0 / 3.0 * math.pi * packing.radii**3)[deposited]
    weighted = sphere_volumes * sphere_volume_weights(packing)[deposited]
    count = packing.n_particles
    volumes = np.bincount(particle, weights=weighted, minlength=count)
    moment = np.bincount(particle, weights=sphere_volumes * packing.centres[deposited, 2], minlength=count)
    heights = moment / np.bincount(particle, weights=sphere_volumes, minlength=count)
    return volumes, heights


def species_figures(
    packing: Packing, particle_species, names, slab: float | None = None
) -> SpeciesFigures:
    """The figures of each species; ``particle_species`` (P,) gives each particle's species index
    into ``names``; ``slab`` is the profile's slab thickness (default: the particle diameter)."""
    species = np.asarray(particle_species, dtype=np.int64).reshape(-1)
    names = tuple(str(n) for n in names)
    if len(species) != packing.n_particles:
        raise ConfigError("species", f"{len(species)} entries", f"one per particle ({packing.n_particles})")
    if len(species) and (species.min() < 0 or species.max() >= len(names)):
        raise ConfigError("species", "an index out of range", f"indices 0..{len(names) - 1}")
    k = len(names)
    volumes, heights = particle_volumes_and_heights(packing)
    counts = np.bincount(species, minlength=k)
    per_volume = np.bincount(species, weights=volumes, minlength=k)
    found = contacts(packing)
    contact_sum = np.bincount(species, weights=found.per_particle, minlength=k)
    height_sum = np.bincount(species, weights=heights, minlength=k)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_contacts = contact_sum / counts
        mean_height = height_sum / counts
    if slab is None:
        slab = particle_diameter(packing) if packing.n_particles else 1.0
    top = float(heights.max()) if len(heights) else 0.0
    edges = np.arange(0.0, top + slab, slab)
    if len(edges) < 2:
        edges = np.array([0.0, slab])
    slabs = np.clip(np.searchsorted(edges, heights, side="right") - 1, 0, len(edges) - 2)
    by_height = np.zeros((len(edges) - 1, k), dtype=np.int64)
    np.add.at(by_height, (slabs, species), 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        composition = by_height / by_height.sum(axis=1, keepdims=True)
    total = max(int(counts.sum()), 1)
    return SpeciesFigures(
        names=names,
        counts=counts,
        number_fractions=counts / total,
        volume_fractions=per_volume / max(float(per_volume.sum()), 1e-300),
        mean_contacts=mean_contacts,
        mean_height=mean_height,
        edges=edges,
        counts_by_height=by_height,
        composition=composition,
    )
