"""Checkpoints of ``sdbd deposit`` (``--checkpoint FILE --every K``, ``--resume``).

A run killed with SIGKILL and resumed must end with the same bytes as an uninterrupted run; a
checkpoint holds whole particles (a multiple of K); damaged or foreign checkpoints are refused with
a clear message and exit code 2.
"""

from __future__ import annotations

import json
import random
import shutil
import signal
import time

import numpy as np
import pytest

from sdbd import checkpoint
from sdbd.cli import main

from . import naive

COUNT, EVERY = 600, 50
COMMAND = ["deposit", "0.01", "1", "3", "1", str(COUNT), "1", "k"]  # spiky n = 3, seed 1
CHECKPOINT = ["--checkpoint", "ck.npz", "--every", str(EVERY), "--quiet"]
OUTPUTS = ("positions/positionsk", "details/statek", "cms/cmsk")


def deposit(directory, monkeypatch, capsys, *args) -> tuple[int, str]:
    """``sdbd deposit ARGS`` in-process in ``directory``; (exit code, stderr)."""
    monkeypatch.chdir(directory)
    code = main(["deposit", *[str(a) for a in args]])
    return code, capsys.readouterr().err


def checkpoint_particles(path) -> tuple[int, np.ndarray, np.ndarray]:
    """(particles, centres, radii) of a checkpoint, read with numpy alone."""
    with np.load(path, allow_pickle=False) as data:
        particle = np.asarray(data["particle"])
        centres = np.asarray(data["centres"])
        radii = np.asarray(data["radii"])
    assert len(centres) == len(radii) == len(particle)
    ids = np.unique(particle)
    assert np.array_equal(ids, np.arange(len(ids)))  # particles 0..k-1, none missing
    assert np.all(np.bincount(particle) == 13)  # whole spiky particles only
    return len(ids), centres, radii


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory, warm_numba, tools):
    directory = tmp_path_factory.mktemp("uninterrupted")
    result = tools.run(COMMAND + ["--quiet"], directory)
    assert result.returncode == 0, result.stderr
    return {name: (directory / name).read_bytes() for name in OUTPUTS}


@pytest.fixture(scope="module")
def killed(tmp_path_factory, warm_numba, tools):
    """The run with checkpoints, killed (SIGKILL) soon after its first checkpoint."""
    directory = tmp_path_factory.mktemp("killed")
    checkpoint = directory / "ck.npz"
    process = tools.popen(COMMAND + CHECKPOINT, directory)
    try:
        deadline = time.monotonic() + 120
        while not checkpoint.exists() and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.002)
        # wait for the second checkpoint (written atomically: a new file replaces the first), then
        # kill at once: the 600 particles take well under a second
        first = checkpoint.stat().st_ino if checkpoint.exists() else None
        while process.poll() is None and time.monotonic() < deadline:
            if checkpoint.stat().st_ino != first:
                break
            time.sleep(0.002)
        process.send_signal(signal.SIGKILL)
        process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == -signal.SIGKILL, "the run ended before it could be killed"
    assert checkpoint.exists()
    saved = directory / "as-killed.npz"
    shutil.copy(checkpoint, saved)
    return directory, saved


def test_killed_run_wrote_no_output(killed):
    directory, _ = killed
    for name in OUTPUTS:
        assert not (directory / name).exists(), name


def test_kill_loses_at_most_the_particles_since_the_last_checkpoint(killed, uninterrupted, tools):
    _, saved = killed
    particles, centres, radii = checkpoint_particles(saved)
    print(f"\nSIGKILL after a checkpoint of {particles} particles")
    assert particles > 0 and particles % EVERY == 0 and particles < COUNT
    # the checkpoint holds the first particles of the run, where the run puts them
    reference = np.loadtxt(uninterrupted["positions/positionsk"].decode().splitlines(), ndmin=2)
    first = reference[: 13 * particles]
    assert np.allclose(radii, first[:, 3], rtol=1e-14, atol=0)
    assert tools.min_image_deviation(centres, first).max() < 1e-9


def test_resumed_run_is_byte_identical_to_an_uninterrupted_run(killed, uninterrupted, tools):
    directory, _ = killed
    result = tools.run(COMMAND + CHECKPOINT + ["--resume"], directory)
    assert result.returncode == 0, result.stderr
    for name in OUTPUTS:
        assert (directory / name).read_bytes() == uninterrupted[name], name
    # the final checkpoint is the whole run
    particles, _, _ = checkpoint_particles(directory / "ck.npz")
    assert particles == COUNT


def test_checkpoints_hold_multiples_of_every(tmp_path, monkeypatch, capsys):
    code, err = deposit(tmp_path, monkeypatch, capsys, "0.01", "2", "3", "1", "23", "1", "e",
                        "--checkpoint", "sub/ck.npz", "--every", "5", "--quiet")
    assert code == 0, err
    particles, centres, _ = checkpoint_particles(tmp_path / "sub" / "ck.npz")
    assert particles == 20  # the last multiple of 5 below 23
    written = np.loadtxt((tmp_path / "positions" / "positionse").read_text().splitlines(), ndmin=2)
    assert len(written) == 23 * 13
    delta = naive.minimum_image(centres - written[: 20 * 13, :3], (3000.0, 3000.0))
    assert np.abs(delta).max() < 1e-9


# ---- refused checkpoints --------------------------------------------------------------------------

SMALL = ["0.01", "1", "3", "1", "30", "1", "r"]


@pytest.fixture(scope="module")
def small_checkpoint(tmp_path_factory):
    """A good checkpoint of the 30-particle run ``SMALL`` (every 20: it holds 20 particles); the
    run's outputs are beside it."""
    directory = tmp_path_factory.mktemp("small")
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(directory)
        assert main(["deposit", *SMALL, "--checkpoint", "ck.npz", "--every", "20", "--quiet"]) == 0
    assert checkpoint_particles(directory / "ck.npz")[0] == 20
    return directory / "ck.npz"


def _resume(tmp_path, monkeypatch, capsys, checkpoint_bytes: bytes, args=SMALL) -> tuple[int, str]:
    (tmp_path / "ck.npz").write_bytes(checkpoint_bytes)
    return deposit(tmp_path, monkeypatch, capsys, *args, "--checkpoint", "ck.npz", "--resume", "--quiet")


def test_resume_from_good_small_checkpoint_works(tmp_path, monkeypatch, capsys, small_checkpoint):
    code, err = _resume(tmp_path, monkeypatch, capsys, small_checkpoint.read_bytes())
    assert code == 0, err
    assert (tmp_path / "positions" / "positionsr").read_bytes() == (
        small_checkpoint.parent / "positions" / "positionsr"
    ).read_bytes()


def test_resume_continues_from_the_checkpoints_pile(tmp_path, monkeypatch, capsys, small_checkpoint):
    """Lift particle 0 of the checkpoint by 500 (and seal it again): the resumed run keeps it
    there (the pile is read from the checkpoint, not recomputed) and deposits exactly the 10
    particles still to come."""
    with np.load(small_checkpoint, allow_pickle=False) as data:
        arrays = {name: np.array(data[name]) for name in checkpoint.ARRAYS}
    centres = arrays["centres"]
    lifted = centres.copy()
    lifted[:13, 2] += 500.0
    meta = {**_meta(small_checkpoint), "digest": checkpoint._digest({**arrays, "centres": lifted})}
    code, err = _resume(tmp_path, monkeypatch, capsys, _rewritten(small_checkpoint, centres=lifted, meta=_encoded(meta)))
    assert code == 0, err
    written = np.loadtxt((tmp_path / "positions" / "positionsr").read_text().splitlines(), ndmin=2)
    assert len(written) == 30 * 13
    assert np.allclose(written[:13, 2], centres[:13, 2] + 500.0, rtol=0, atol=1e-9)
    assert np.allclose(written[13 : 20 * 13, :3], centres[13:], rtol=0, atol=1e-9)


def _damaged(raw: bytes) -> dict[str, bytes]:
    rng = random.Random(12345)
    flipped = bytearray(raw)
    for i in range(len(raw) // 3, len(raw) // 3 + 64):
        flipped[i] ^= 0xFF
    return {
        "empty": b"",
        "truncated-half": raw[: len(raw) // 2],
        "truncated-end": raw[:-5],
        "random-bytes": bytes(rng.randrange(256) for _ in range(4096)),
        "random-zip-magic": b"PK\x03\x04" + bytes(rng.randrange(256) for _ in range(4096)),
        "bit-flips": bytes(flipped),
        "text": b"this is not a checkpoint\n",
    }


DAMAGE = ["empty", "truncated-half", "truncated-end", "random-bytes", "random-zip-magic", "bit-flips", "text"]


@pytest.mark.parametrize("damage", DAMAGE)
def test_corrupt_checkpoint_is_refused(tmp_path, monkeypatch, capsys, small_checkpoint, damage, tools):
    code, err = _resume(tmp_path, monkeypatch, capsys, _damaged(small_checkpoint.read_bytes())[damage])
    assert code == 2
    tools.assert_clean_error(err, "checkpoint")
    assert not (tmp_path / "positions" / "positionsr").exists()


def _rewritten(path, **changes) -> bytes:
    """The checkpoint at ``path`` with some arrays replaced (None: removed), as bytes."""
    with np.load(path, allow_pickle=False) as data:
        arrays = {name: np.asarray(data[name]) for name in data.files}
    for name, value in changes.items():
        if value is None:
            arrays.pop(name)
        else:
            arrays[name] = value
    target = path.parent / "rewritten.npz"
    np.savez(target, **arrays)
    return target.read_bytes()


def _meta(path) -> dict:
    with np.load(path, allow_pickle=False) as data:
        return json.loads(bytes(np.asarray(data["meta"])).decode())


def _encoded(meta) -> np.ndarray:
    return np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)


@pytest.mark.parametrize(
    "case",
    ["no-meta", "meta-not-json", "meta-a-list", "no-counters", "short-centres", "nan-centres", "negative-radii",
     "no-stream", "other-particle-order", "sphere-moved", "no-digest"],
)
def test_damaged_checkpoint_contents_are_refused(tmp_path, monkeypatch, capsys, small_checkpoint, case, tools):
    """Well-formed archives with wrong contents: refused with a message, never a traceback."""
    with np.load(small_checkpoint, allow_pickle=False) as data:
        centres, radii, particle = (np.asarray(data[n]) for n in ("centres", "radii", "particle"))
    meta = _meta(small_checkpoint)
    no_counters = {k: v for k, v in meta.items() if k not in ("settled", "events")}
    changes = {
        "no-meta": {"meta": None},
        "meta-not-json": {"meta": np.frombuffer(b"{not json", dtype=np.uint8)},
        "meta-a-list": {"meta": _encoded([meta])},
        "no-counters": {"meta": _encoded(no_counters)},
        "short-centres": {"centres": centres[:-13, :]},
        "nan-centres": {"centres": np.where(np.arange(len(centres))[:, None] == 5, np.nan, centres)},
        "negative-radii": {"radii": -radii},
        "no-stream": {"stream": None},
        "other-particle-order": {"particle": particle[::-1].copy()},
        "sphere-moved": {"centres": np.where(np.arange(len(centres))[:, None] == 5, centres + [0, 0, 1e-6], centres)},
        "no-digest": {"meta": _encoded({k: v for k, v in meta.items() if k != "digest"})},
    }[case]
    code, err = _resume(tmp_path, monkeypatch, capsys, _rewritten(small_checkpoint, **changes))
    assert code == 2
    tools.assert_clean_error(err, "checkpoint")


@pytest.mark.parametrize(
    "position, value, differs",
    [(1, "2", "seed"), (0, "0.02", "dphi"), (2, "4", "shape"), (4, "40", "count"), (5, "0", "redrop")],
)
def test_mismatched_checkpoint_names_what_differs(
    tmp_path, monkeypatch, capsys, small_checkpoint, position, value, differs, tools
):
    args = list(SMALL)
    args[position] = value
    code, err = _resume(tmp_path, monkeypatch, capsys, small_checkpoint.read_bytes(), args)
    assert code == 2
    line = tools.assert_clean_error(err, "checkpoint", differs)
    for other in {"seed", "dphi", "shape", "count", "redrop"} - {differs}:
        assert other not in line, line


def test_mismatched_cell_is_refused(tmp_path, monkeypatch, capsys, small_checkpoint, tools):
    (tmp_path / "input").write_text("nx: 20\ndx: 120\n")
    code, err = _resume(tmp_path, monkeypatch, capsys, small_checkpoint.read_bytes())
    assert code == 2
    tools.assert_clean_error(err, "checkpoint", "cell")


def test_resume_without_checkpoint_option(tmp_path, monkeypatch, capsys, tools):
    code, err = deposit(tmp_path, monkeypatch, capsys, *SMALL, "--resume", "--quiet")
    assert code == 2
    tools.assert_clean_error(err, "checkpoint")
    assert not (tmp_path / "positions").exists()


def test_resume_from_a_missing_checkpoint(tmp_path, monkeypatch, capsys, tools):
    code, err = deposit(tmp_path, monkeypatch, capsys, *SMALL, "--checkpoint", "none.npz", "--resume", "--quiet")
    assert code == 2
    tools.assert_clean_error(err, "checkpoint", "none.npz")


@pytest.mark.parametrize("every", ["0", "-3", "x", "2.5"])
def test_bad_every(tmp_path, monkeypatch, capsys, every, tools):
    code, err = deposit(tmp_path, monkeypatch, capsys, *SMALL, "--checkpoint", "ck.npz", "--every", every)
    assert code == 2
    tools.assert_clean_error(err, "every")


def test_refused_resume_keeps_the_earlier_output(tmp_path, monkeypatch, capsys, small_checkpoint, tools):
    code, err = deposit(tmp_path, monkeypatch, capsys, *SMALL, "--quiet")
    assert code == 0, err
    before = {name: (tmp_path / name).read_bytes() for name in ("positions/positionsr", "details/stater", "cms/cmsr")}
    code, err = _resume(tmp_path, monkeypatch, capsys, small_checkpoint.read_bytes()[:100])
    assert code == 2
    after = {name: (tmp_path / name).read_bytes() for name in before}
    assert after == before


def test_console_script_corrupt_checkpoint(tmp_path, small_checkpoint, tools):
    (tmp_path / "ck.npz").write_bytes(small_checkpoint.read_bytes()[:1000])
    result = tools.run(["deposit", *SMALL, "--checkpoint", "ck.npz", "--resume"], tmp_path)
    assert result.returncode == 2
    tools.assert_clean_error(result.stderr, "checkpoint")
