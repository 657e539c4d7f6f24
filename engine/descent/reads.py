"""What a descent read of the pile, for the speculative deposition (`sdbd.descent.speculative`).

A descent's result depends on the pile only through the cell lists it walks (``head`` of a cell,
then ``next_in_cell``) and the column tops it reads (``column_top``, where a fall starts each
column). Every query of the descent kernels notes, per grid column, the layers whose cells it
walked and whether it read the column's top (`note_column`). A speculative descent's result is
then the serial one as long as no sphere was added to those cells and no such column's top
changed: `sdbd.descent.speculative` checks that before committing it.

The log (`Reads`) belongs to one thread and is reused descent after descent without clearing:
each column carries the number of the descent that last touched it (``stamp``), so a descent's
first note of a column starts that column afresh, and ``columns`` lists the columns in the order
they were first touched. The serial path passes a disabled log (`no_reads`): a note returns at once.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..jit import helper


class Reads(NamedTuple):
    """One thread's log of the reads of its current descent.

    Attributes
    ----------
    enabled : False on the serial path (nothing is noted).
    descent : (1,) int64, the number of the current descent (`start_descent` counts it up).
    stamp : (C,) int64 per grid column (``wx * cells_y + wy``), the descent that last noted it.
    low, high : (C,) int64, the lowest and highest layer noted in the column by that descent.
    top : (C,) bool, whether that descent read the column's top.
    columns : (R,) int64, the columns noted by the current descent, in order (at most R kept).
    touched : (1,) int64, how many columns the current descent noted (more than R: some not kept).
    """

    enabled: bool
    descent: np.ndarray
    stamp: np.ndarray
    low: np.ndarray
    high: np.ndarray
    top: np.ndarray
    columns: np.ndarray
    touched: np.ndarray


def make_reads(columns: int, room: int) -> Reads:
    """An enabled log for a grid of ``columns`` columns, keeping up to ``room`` columns a descent."""
    return Reads(
        True, np.zeros(1, np.int64), np.full(columns, -1, np.int64), np.zeros(columns, np.int64),
        np.zeros(columns, np.int64), np.zeros(columns, np.bool_), np.zeros(room, np.int64), np.zeros(1, np.int64),
    )


def no_reads() -> Reads:
    """The disabled log of the serial path."""
    empty = np.zeros(0, np.int64)
    return Reads(False, np.zeros(1, np.int64), empty, empty, empty, np.zeros(0, np.bool_), empty, np.zeros(1, np.int64))


@helper
def start_descent(reads):
    """Begin the log of a new descent (its columns start afresh)."""
    reads.descent[0] += 1
    reads.touched[0] = 0


@helper
def note_column(reads, column, low, high, top):
    """Note that the descent walked the cells of layers ``low .. high`` of grid ``column`` (none
    when ``low > high``) and, when ``top``, read the column's top (then ``high`` is that top)."""
    if not reads.enabled:
        return
    if reads.stamp[column] != reads.descent[0]:
        reads.stamp[column] = reads.descent[0]
        reads.low[column] = low
        reads.high[column] = high
        reads.top[column] = top
        touched = reads.touched[0]
        if touched < len(reads.columns):
            reads.columns[touched] = column
        reads.touched[0] = touched + 1
        return
    reads.low[column] = min(reads.low[column], low)
    reads.high[column] = max(reads.high[column], high)
    reads.top[column] = reads.top[column] or top
