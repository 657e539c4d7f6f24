"""The event loop allocates nothing: numba's own allocation counter (``NUMBA_NRT_STATS``) does not
grow with the number of events, on the one-particle path or in the batch kernel."""

from __future__ import annotations

import json
import os
import subprocess
import sys

PROBE = """
import json
from numba.core.runtime import rtsys
from sdbd.config import Config
from sdbd.deposition import Deposition
from sdbd.shape_library import cube

def allocations(action):
    before = rtsys.get_allocation_stats().alloc
    action()
    return rtsys.get_allocation_stats().alloc - before

run = Deposition(Config(shape=cube(5), count=100, seed=3))
run.run(40)
steps = []
for _ in range(25):
    count = allocations(lambda: steps.append(run.step().events))
    steps[-1] = (steps[-1], count)
batches = []
for n in (20, 35):
    run = Deposition(Config(shape=cube(5), count=100, seed=3))
    run.run(40)
    count = allocations(lambda: run.run(n))
    batches.append((int(run.outcomes().events[40:40 + n].sum()), count))
print(json.dumps({"steps": steps, "batches": batches}))
"""


def test_allocations_do_not_grow_with_events():
    env = dict(os.environ, NUMBA_NRT_STATS="1")
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True)
    found = json.loads(out.stdout.strip().splitlines()[-1])
    steps = found["steps"]
    events = [e for e, _ in steps]
    assert max(events) >= 8 * min(events)  # particles of very different lengths
    assert len({count for _, count in steps}) == 1  # the same per particle, whatever its events
    assert steps[0][1] < 100  # the per-call scratch, not per event
    (few_events, few), (more_events, more) = found["batches"]
    assert more_events > 1.5 * few_events and more == few < 100
