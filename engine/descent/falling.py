"""Free fall (spec §4.0): the cluster drops vertically onto a fixed sphere or the floor.

The earliest event is the smallest fall distance over all cluster spheres. Columns are scanned
from their top cell down and abandoned as soon as no lower cell can hold an earlier hit.
"""

from __future__ import annotations

import math


from ..jit import helper
from .neighbours import wrapped_cell
from .state import FALL_ON_GROUND, FALL_ON_SPHERE, FIRST, GROUND, NONE, ON_GROUND, clear_tabu, set_contact, set_event


@helper
def fall(world, radii, pile, state, eps_z):
    """Find the end of a free fall; update ``state`` and return the drop distance.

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
    grid = pile.grid
    centres = pile.centres
    head = pile.head
    next_in_cell = pile.next_in_cell
    best = math.inf
    best_k = NONE  # NONE, not -1: numba would compile the callees again for a literal -1
    best_j = NONE
    tabu_sphere = state.tabu_sphere
    tabu_fixed = state.tabu_fixed
    for k in range(len(radii)):
        x, y, z = world[k, 0], world[k, 1], world[k, 2]
        reach = radii[k] + grid.rmax
        ix0 = int(math.floor((x - reach) / grid.cell_x))
        ix1 = int(math.floor((x + reach) / grid.cell_x))
        iy0 = int(math.floor((y - reach) / grid.cell_y))
        iy1 = int(math.floor((y + reach) / grid.cell_y))
        ix1 = min(ix1, ix0 + grid.cells_x - 1)
        iy1 = min(iy1, iy0 + grid.cells_y - 1)
        for ix in range(ix0, ix1 + 1):
            wx, shift_x = wrapped_cell(ix, grid.cells_x, grid.period_x)
            for iy in range(iy0, iy1 + 1):
                wy, shift_y = wrapped_cell(iy, grid.cells_y, grid.period_y)
                for iz in range(pile.column_top[wx, wy], -1, -1):
                    # highest contact height any sphere of this cell (or lower) could give
                    cell_top = grid.z_low + (iz + 1) * grid.cell_z
                    if z - (cell_top + reach) > best:
                        break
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
    ground_k = NONE
    for k in range(len(radii)):
        drop = world[k, 2] - radii[k]
        if drop > -eps_z and drop < best:
            best = drop
            ground_k = k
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
