"""The code blocks of README.md and docs/*.md run as written.

Every ```python block runs in a fresh interpreter (``python -c``, as pasted into a session), in an
empty folder holding a copy of ``docs/`` (the blocks name ``docs/sweep_example.toml``). Of the
```bash blocks, every ``sdbd ...`` command runs (in order, one folder per block; the parts of a
line joined by ``&&`` that are not ``sdbd`` commands, such as ``pip install``, are the set-up's
business and are left out), except those that cannot end, cannot run here or are not cheap, each
named with its reason in `NOT_RUN`. A file the blocks take from the user, ``grain.stl``, is written first: an ellipsoid
with semi-axes 90, 45, 45 (the fit report's mesh in docs/shapes.md). Nothing is made smaller: a
block that takes more than a few seconds is marked slow.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.MULTILINE | re.DOTALL)

#: ``sdbd`` commands not run, with the reason: a server that runs until stopped, a sweep on a
#: scheduler of the reader's cluster, the worked example's minutes of CPU
NOT_RUN = {
    "sdbd serve": "runs until stopped (tests/test_app_server.py and .ci/smoke run it)",
    "--scheduler tcp://": "needs a Dask scheduler at that address",
    "sweep docs/sweep_example.toml": "the worked example, 50 cases of 3000 particles, is not cheap "
                                     "(tests/test_sweep.py runs smaller sweeps on local clusters)",
}
#: Python blocks not run: they start jobs on a batch system (SLURM) through dask-jobqueue
NOT_RUN_PYTHON = {"SLURMCluster(": "starts SLURM jobs through dask-jobqueue"}
#: blocks that take a few seconds or less: the quick lane runs them (the rest are marked slow)
QUICK = {"README.md:python:1"}


def blocks():
    """(document, language, number of that language in the document, first line, text)."""
    found = []
    for document in DOCUMENTS:
        text = document.read_text(encoding="utf-8")
        counts: dict[str, int] = {}
        for match in FENCE.finditer(text):
            language = match.group(1)
            if language not in ("python", "bash"):
                continue
            counts[language] = counts.get(language, 0) + 1
            line = text[: match.start()].count("\n") + 1
            found.append((document, language, counts[language], line, match.group(2)))
    return found


def _param(block):
    document, language, number, line, text = block
    name = f"{document.name}:{language}:{number}"
    marks = () if name in QUICK else (pytest.mark.slow,)
    return pytest.param(block, id=f"{name} (line {line})", marks=marks)


def _folder(tmp_path: Path) -> Path:
    shutil.copytree(ROOT / "docs", tmp_path / "docs", ignore=shutil.ignore_patterns("*.png", "shapes"))
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=4)
    mesh.apply_scale([90.0, 45.0, 45.0])
    mesh.export(tmp_path / "grain.stl")
    return tmp_path


def sdbd_commands(text: str) -> list[list[str]]:
    """The ``sdbd`` commands of a shell block, in order, as argument lists (without ``sdbd``)."""
    commands = []
    for line in text.splitlines():
        words = shlex.split(line, comments=True)
        part: list[str] = []
        for word in [*words, "&&"]:
            if word != "&&":
                part.append(word)
                continue
            if part and part[0] == "sdbd":
                commands.append(part[1:])
            part = []
    return commands


def _skip_reason(command: list[str]) -> str | None:
    line = " ".join(["sdbd", *command])
    return next((why for what, why in NOT_RUN.items() if what in line), None)


@pytest.mark.parametrize("block", [_param(b) for b in blocks() if b[1] == "python"])
def test_python_block_runs_as_written(block, tmp_path, warm_numba):
    document, _, _, line, text = block
    for what, why in NOT_RUN_PYTHON.items():
        if what in text:
            pytest.skip(f"{document.name} line {line}: {why}")
    result = subprocess.run([sys.executable, "-c", text], cwd=_folder(tmp_path), capture_output=True, text=True,
                            timeout=900)
    assert result.returncode == 0, f"{document.name} line {line}:\n{result.stderr}"


@pytest.mark.parametrize("block", [_param(b) for b in blocks() if b[1] == "bash" and sdbd_commands(b[4])])
def test_shell_block_sdbd_commands_run_as_written(block, tmp_path, warm_numba, tools):
    document, _, _, line, text = block
    folder = _folder(tmp_path)
    ran = 0
    for command in sdbd_commands(text):
        if _skip_reason(command):
            continue
        result = tools.run(command, folder, timeout=900)
        assert result.returncode == 0, f"{document.name} line {line}: sdbd {shlex.join(command)}\n{result.stderr}"
        ran += 1
    if not ran:
        pytest.skip(f"{document.name} line {line}: " + "; ".join(filter(None, map(_skip_reason, sdbd_commands(text)))))


def test_the_block_reader_finds_the_commands_and_the_blocks():
    assert sdbd_commands("pip install -e . && sdbd serve   # comment\nsdbd deposit 0.01 1 3 'a b' 2 1 t\n") == [
        ["serve"], ["deposit", "0.01", "1", "3", "a b", "2", "1", "t"]]
    names = {f"{d.name}:{language}" for d, language, *_ in blocks()}
    assert {"README.md:python", "README.md:bash", "shapes.md:bash"} <= names
    assert all(name in {f"{d.name}:{language}:{n}" for d, language, n, *_ in blocks()} for name in QUICK)
