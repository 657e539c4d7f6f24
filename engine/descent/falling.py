"""Free fall (spec §4.0): the cluster drops vertically onto a fixed sphere or the floor.

The earliest event is the smallest fall distance over all cluster spheres. Columns are scanned
from their top cell down and abandoned as soon as no lower cell can hold an earlier hit; a first
pass over the top cells bounds that search, so its cost does not grow with the pile's height.
"""

from __future__ import annotations

import math

from ..jit import helper
from ..neighbours import cell_range, wrapped_cell
from .reads import note_column
from .state import FALL_ON_GROUND, FALL_ON_SPHERE, FIRST, GROUND, NONE, ON_GROUND, clear_tabu, set_contact, set_event


#: Cells below each column's top that the first pass reads to bound the fall (see `fall`).
SURFACE_CELLS = 2


@helper
def _earliest_hit(world, radii, pile, tabu_sphere, tabu_fixed, eps_z, depth, bound):
    """``(drop, k, j)``: the shortest fall of a cluster sphere ``k`` onto a fixed sphere ``j``
    (drop > -eps_z; the tabu pair skipped), inf and NONE for none. Each column under a sphere is
    read from its top cell down, at most ``depth`` cells, and not into cells that cannot give a drop
    of at most ``bound`` (cells are read in a fixed order, so the first of equal drops wins). The
    walk is written out here for speed (see `sdbd.neighbours`)."""
    grid = pile.grid
    centres = pile.centres
    head = pile.head
    next_in_cell = pile.next_in_cell
    best = math.inf
    best_k = NONE
    best_j = NONE
    for k in range(len(radii)):
        x, y, z = world[k, 0], world[k, 1], world[k, 2]
        reach = radii[k] + grid.rmax
        ix0, ix1 = cell_range(x - reach, x + reach, grid.cell_x, grid.cells_x)
        iy0, iy1 = cell_range(y - reach, y + reach, grid.cell_y, grid.cells_y)
        for ix in range(ix0, ix1 + 1):
            wx, shift_x = wrapped_cell(ix, grid.cells_x, grid.period_x)
            for iy in range(iy0, iy1 + 1):
                wy, shift_y = wrapped_cell(iy, grid.cells_y, grid.period_y)
                top = pile.column_top[wx, wy]
                lowest = top  # the lowest layer walked (the top is read in any case)
                for iz in range(top, max(top - depth, -1), -1):
                    # highest contact height any sphere of this cell (or lower) could give
                    cell_top = grid.z_low + (iz + 1) * grid.cell_z
                    if z - (cell_top + reach) > min(best, bound):
                        break
                    lowest = iz
                    j = head[wx, wy, iz]
                    while j >= 0:
                        if not (k == tabu_sphere and j == tabu_fixed):
                            dx = x - (centres[j, 0] + shift_x)
                            dy = y - (centres[j, 1] + shift_y)
                            sigma = math.sqrt(dx * dx + dy * dy)
                            reach_kj = radii[k] + pile.radii[j]
                            if sigma < reach_kj:
                                contact_z = centres[j, 2] + math.sqrt((reach_kj - sigma) * (reach_kj + sigma))
                                drop = z - contact_z
                                if drop > -eps_z and drop < best:
                                    best = drop
                                    best_k = k
                                    best_j = j
                        j = next_in_cell[j]
                note_column(pile.reads, wx * grid.cells_y + wy, lowest, top, True)
    return best, best_k, best_j


@helper
def fall(world, radii, pile, state, eps_z):
    """Find the end of a free fall; update ``state`` and return the drop distance.

    Two passes over the columns under the cluster: the first reads only the top `SURFACE_CELLS`
    of each, and the shortest fall it finds (or the fall to the floor) bounds the second, full
    one, so that no column is read down to the floor just because it was read before the column
    holding the hit. The bound is a fall that exists, so the second pass skips only cells that
    cannot hold the shortest fall or one equal to it: the result is that of one full pass.

    Parameters
    ----------
    world : (K, 3) float64
        Cluster sphere centres; ``radii`` (K,) their radii.
    pile : PileArrays
        The fixed spheres and their grid.
    state : STATE record
        Descent state, updated in place (its tabu contact is skipped, then cleared).
    eps_z : float
        Allowed rise (a hit up to ``eps_z`` above a sphere still counts).
    """
    floor = math.inf  # the fall to the floor (of the first sphere to reach it): it bounds the search too
    floor_k = NONE
    for k in range(len(radii)):
        drop = world[k, 2] - radii[k]
        if drop > -eps_z and drop < floor:
            floor = drop
            floor_k = k
    tabu_sphere = state.tabu_sphere
    tabu_fixed = state.tabu_fixed
    surface, _, _ = _earliest_hit(world, radii, pile, tabu_sphere, tabu_fixed, eps_z, SURFACE_CELLS, floor)
    best, best_k, best_j = _earliest_hit(
        world, radii, pile, tabu_sphere, tabu_fixed, eps_z, pile.head.shape[2], min(surface, floor)
    )
    ground_k = NONE
    if floor < best:  # the floor wins only when strictly nearer than every fixed sphere
        best = floor
        ground_k = floor_k
    clear_tabu(state)
    state.contacts = 1
    if ground_k >= 0:
        state.status = ON_GROUND
        set_contact(state, FIRST, ground_k, GROUND)
        set_event(state, FALL_ON_GROUND, ground_k, GROUND)
    else:
        set_contact(state, FIRST, best_k, best_j)
        set_event(state, FALL_ON_SPHERE, best_k, best_j)
    return best
