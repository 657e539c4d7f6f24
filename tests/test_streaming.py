"""What ``deposit`` keeps up to date during the run so that a stop costs the same at any pile size
(`sdbd.cli.streaming`): the positions file written in the background, the overlap count kept as
spheres come, a checkpoint write dropped at a stop. Each gives what the whole-pile function gives.
"""

from __future__ import annotations

import errno
import time

import numpy as np
import pytest

from sdbd import checkpoint
from sdbd.cli import main, streaming
from sdbd.config import Cell, Config
from sdbd.deposition import Deposition
from sdbd.packing_files import format_positions
from sdbd.pile import Pile
from sdbd.shape_library import spiky

CELL = Cell.square(900.0)


def _grown_pile(side: float, count: int, seed: int) -> tuple[Pile, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    radii = rng.uniform(10.0, 30.0, count)
    centres = np.column_stack([rng.uniform(0, side, count), rng.uniform(0, side, count),
                               radii + rng.uniform(0, 300, count)])
    return Pile((side, side), 30.0), centres, radii


@pytest.mark.parametrize("side", [100.0, 150.0, 200.0, 900.0])  # 1, 2, 3 and 13 grid cells a period
def test_the_tally_of_a_growing_pile_is_the_count_of_the_whole(side):
    """Spheres added in random steps, the tally updated after each: the same pairs and the same
    deepest overlap as one count of the finished pile (which `test_memory` checks pair by pair)."""
    for seed in range(3):
        pile, centres, radii = _grown_pile(side, 300, seed)
        tally = streaming.OverlapTally(pile, 1e-6)
        steps = np.sort(np.random.default_rng(seed).choice(np.arange(1, 300), 12, replace=False))
        for start, stop in zip([0, *steps], [*steps, 300]):
            pile.add(centres[start:stop], radii[start:stop], particle=np.arange(start, stop))
            tally.update()
        whole = pile.overlaps(1e-6)
        assert whole[0] > 10
        assert (tally.pairs, tally.worst) == whole


def test_the_count_from_first_is_what_the_later_spheres_add():
    pile, centres, radii = _grown_pile(200.0, 200, 7)
    pile.add(centres, radii, particle=np.arange(200))
    earlier = Pile((200.0, 200.0), 30.0)
    earlier.add(centres[:120], radii[:120], particle=np.arange(120))
    assert pile.overlaps(1e-6, first=0) == pile.overlaps(1e-6)
    assert earlier.overlaps(1e-6)[0] + pile.overlaps(1e-6, first=120)[0] == pile.overlaps(1e-6)[0]


def _run(count: int = 30) -> Deposition:
    run = Deposition(Config(shape=spiky(3), count=count, cell=CELL, seed=2))
    return run


def test_the_background_writer_writes_the_whole_text(tmp_path, monkeypatch):
    """Particles settled in steps, each step handed to the writer: the file is the text of the
    whole pile, byte for byte (chunk boundaries fall anywhere)."""
    monkeypatch.setattr(streaming, "WRITE_CHUNK", 7)
    run = _run()
    writer = streaming.PositionsWriter(tmp_path / "p" / "positions", run.pile, backlog=20)
    while not run.done:
        run.run(4)
        writer.advance(run.pile.count)
    assert writer.finish(run.pile.count) is None
    assert (tmp_path / "p" / "positions").read_text() == format_positions(run.packing())
    assert sorted(p.name for p in (tmp_path / "p").iterdir()) == ["positions"]  # no temporary left


def test_the_writer_holds_the_run_back_to_its_backlog(tmp_path, monkeypatch):
    """A slow writer: `advance` returns only when at most ``backlog`` spheres are unwritten, so
    the tail a stop must write stays bounded whatever the writer's speed."""
    real = streaming.position_lines

    def slow(centres, radii):
        time.sleep(0.01)
        return real(centres, radii)

    monkeypatch.setattr(streaming, "position_lines", slow)
    monkeypatch.setattr(streaming, "WRITE_CHUNK", 5)
    run = _run(40)
    writer = streaming.PositionsWriter(tmp_path / "positions", run.pile, backlog=26)
    worst = 0
    while not run.done:
        run.run(3)
        writer.advance(run.pile.count)
        worst = max(worst, run.pile.count - writer.written)
    assert worst <= 26
    assert writer.finish(run.pile.count) is None
    assert (tmp_path / "positions").read_text() == format_positions(run.packing())


def test_a_stopping_run_is_not_held_back(tmp_path, monkeypatch):
    monkeypatch.setattr(streaming, "position_lines", lambda c, r: time.sleep(0.2) or "")
    run = _run(10)
    run.run()
    writer = streaming.PositionsWriter(tmp_path / "positions", run.pile, backlog=1)
    began = time.perf_counter()
    writer.advance(run.pile.count, stopping=lambda: True)
    assert time.perf_counter() - began < 0.15
    writer.discard()
    assert list(tmp_path.iterdir()) == []


def test_a_failing_write_leaves_the_file_as_it_was(tmp_path, monkeypatch):
    target = tmp_path / "positions"
    target.write_text("the earlier run\n")
    run = _run(10)
    run.run()

    def full(centres, radii):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(streaming, "position_lines", full)
    writer = streaming.PositionsWriter(target, run.pile)
    writer.advance(run.pile.count)
    error = writer.finish(run.pile.count)
    assert isinstance(error, OSError) and error.errno == errno.ENOSPC
    assert target.read_text() == "the earlier run\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["positions"]


def test_deposit_writes_the_positions_whole_when_the_background_write_failed(tmp_path, monkeypatch, capsys):
    """The README's rule: a write that fails still leaves the other outputs; here the background
    write fails once (a full disk for a moment) and the end writes the file whole, as before."""
    monkeypatch.chdir(tmp_path)
    assert main(["deposit", "0.01", "1", "3", "1", "6", "1", "a", "--quiet"]) == 0
    expected = (tmp_path / "positions" / "positionsa").read_bytes()
    failed = []

    def full_once(centres, radii):
        failed.append(1)
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(streaming, "position_lines", full_once)
    assert main(["deposit", "0.01", "1", "3", "1", "6", "1", "b", "--quiet"]) == 0, capsys.readouterr().err
    assert failed and (tmp_path / "positions" / "positionsb").read_bytes() == expected
    assert sorted(p.name for p in (tmp_path / "positions").iterdir()) == ["positionsa", "positionsb"]


def test_a_checkpoint_write_is_dropped_at_a_stop(tmp_path):
    """``abort`` raising during the write: the checkpoint before stays whole, no temporary left."""
    run = _run(20)
    run.run(10)
    path = tmp_path / "ck.npz"
    checkpoint.save_checkpoint(path, run)
    before = path.read_bytes()
    run.run(5)
    calls = []

    class Stop(Exception):
        pass

    def abort():
        calls.append(1)
        if len(calls) > 3:
            raise Stop

    with pytest.raises(Stop):
        checkpoint.save_checkpoint(path, run, abort=abort)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ck.npz"]
    resumed = _run(20)
    checkpoint.load_checkpoint(path, resumed)
    assert resumed.settled == 10


def test_the_checkpoint_digest_in_pieces_is_the_digest_of_the_whole(monkeypatch):
    run = _run(20)
    run.run()
    arrays = {"centres": run.pile.centres, "radii": run.pile.radii, "particle": run.pile.particle,
              "stream": run.stream.get_state()}
    whole = checkpoint._digest(arrays)
    monkeypatch.setattr(checkpoint, "DIGEST_CHUNK", 100)
    assert checkpoint._digest(arrays, abort=lambda: None) == whole
