"""``sdbd verify POSITIONS DPHI SEED N PARTICLE [--count K] [--json]`` on the original's files.

Each particle of the original's file is dropped on the original's own sediment; a faithful engine
lands (almost) every one where the original did (/work/shared/reference/README.md).
"""

from __future__ import annotations

import gzip
import json

import numpy as np
import pytest

from sdbd.cli import main

KEYS = {"particles", "matched", "tolerance", "max_deviation", "first_mismatch", "events_mean", "redrops"}
REDROPPED = (1978, 3038, 3322)  # the original redropped these particles (README)


def verify_json(tools, cwd, *args) -> tuple[int, dict]:
    result = tools.run(["verify", *args, "--json"], cwd)
    assert "Traceback" not in result.stderr, result.stderr
    assert result.returncode in (0, 1), result.stderr
    report = json.loads(result.stdout)  # ONE JSON object and nothing else
    assert isinstance(report, dict)
    return result.returncode, report


@pytest.fixture(scope="module")
def spiky_report(tmp_path_factory, warm_numba, tools):
    return verify_json(tools, tmp_path_factory.mktemp("v"), tools.SPIKY_1000, "0.01", "1", "3", "1")


@pytest.fixture(scope="module")
def spheres_report(tmp_path_factory, warm_numba, tools):
    return verify_json(tools, tmp_path_factory.mktemp("v"), tools.SPHERES_1000, "0.01", "1", "1", "0")


@pytest.fixture(scope="module")
def redrop_report(tmp_path_factory, warm_numba, tools):
    return verify_json(tools, tmp_path_factory.mktemp("v"), tools.SPIKY_4000, "0.003", "1", "3", "1")


def _check_report(report: dict, particles: int, largest: float) -> None:
    """The report's keys, its particles, the tolerance (1e-6: the README's and the reference's
    acceptance test) and a largest deviation below ``largest``."""
    assert KEYS <= set(report), sorted(KEYS - set(report))
    assert report["particles"] == particles
    assert report["tolerance"] == 1e-6
    assert 0 <= report["max_deviation"] <= largest


@pytest.mark.slow  # 1000 drops; the quick variant checks the first 50
def test_spiky_all_1000_match(spiky_report):
    code, report = spiky_report
    _check_report(report, 1000, 1e-8)  # the reference's README: all within 7.3e-9 (this one 7.7e-9)
    assert code == 0
    assert report["matched"] == 1000
    assert report["first_mismatch"] is None
    assert report["max_deviation"] <= report["tolerance"]
    assert report["redrops"] == 0  # README: neither nudges nor redrops in the N = 1000 runs
    assert report.get("mismatches", []) == []
    # the original's 11.3 events per particle for spiky n = 3, N = 1000 (to its printed digit)
    assert report["events_mean"] == pytest.approx(11.3, abs=0.05)


@pytest.mark.slow  # 1000 drops; the quick variant checks the first 50 spiky
def test_spheres_all_1000_match(spheres_report, tools):
    code, report = spheres_report
    _check_report(report, 1000, 1e-10)  # README: the largest deviation 4.5e-11
    assert code == 0
    assert report["matched"] == 1000
    assert report["first_mismatch"] is None
    assert report["redrops"] == 0
    # at least one event (the fall) per sphere and one more for each resting on spheres (read from
    # the original's file); at most the reference's 2.1, which a rounding tie raises (its README)
    positions = tools.load_positions(tools.SPHERES_1000)
    on_spheres = float(np.mean(positions[:, 2] - positions[:, 3] > 1e-6))
    assert 1.0 + on_spheres <= report["events_mean"] <= 2.1


@pytest.mark.slow  # 100 drops through the console script
def test_plain_output_exit_code_zero(tmp_path, tools):
    result = tools.run(["verify", tools.SPIKY_1000, "0.01", "1", "3", "1", "--count", "100"], tmp_path)
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr
    assert "100" in result.stdout
    with pytest.raises(json.JSONDecodeError):
        json.loads(result.stdout)


def test_count_checks_only_the_first_particles(tmp_path, tools):
    code, report = verify_json(tools, tmp_path, tools.SPIKY_1000, "0.01", "1", "3", "1", "--count", "50")
    _check_report(report, 50, 1e-8)
    assert code == 0 and report["matched"] == 50 and report["first_mismatch"] is None


@pytest.mark.slow
def test_redropped_particles_match(redrop_report):
    code, report = redrop_report
    _check_report(report, 4000, 1e-4)  # README: the three that miss are off by 3e-6 to 3.5e-5
    assert report["redrops"] == 3
    assert report["matched"] >= 0.99 * 4000
    failing = [item["particle"] for item in report["mismatches"]]
    print(f"\ndphi 0.003, N 4000: {report['matched']} of 4000 match; mismatches {failing}")
    assert len(failing) == 4000 - report["matched"]
    assert all(0 <= k < 4000 for k in failing)
    for k in REDROPPED:
        assert k not in failing, f"redropped particle {k} lands elsewhere"
    assert report["first_mismatch"] == (min(failing) if failing else None)
    assert code == (0 if not failing else 1)


# ---- bad input ------------------------------------------------------------------------------------


def _verify(tmp_path, monkeypatch, capsys, *args) -> tuple[int, str]:
    monkeypatch.chdir(tmp_path)
    code = main(["verify", *[str(a) for a in args]])
    return code, capsys.readouterr().err


def _spiky_lines(tools) -> list[str]:
    return gzip.decompress(tools.SPIKY_1000.read_bytes()).decode().splitlines()


@pytest.mark.parametrize("drop", [1, 12, 14])
def test_sphere_count_not_a_multiple_of_13(tmp_path, monkeypatch, capsys, drop, tools):
    lines = _spiky_lines(tools)[: 13 * 20 - drop]
    (tmp_path / "short.txt").write_text("\n".join(lines) + "\n")
    code, err = _verify(tmp_path, monkeypatch, capsys, "short.txt", "0.01", "1", "3", "1")
    assert code == 2
    tools.assert_clean_error(err, "short.txt")


def test_console_script_wrong_sphere_count(tmp_path, tools):
    lines = _spiky_lines(tools)[:100]
    (tmp_path / "short.txt").write_text("\n".join(lines) + "\n")
    result = tools.run(["verify", "short.txt", "0.01", "1", "3", "1", "--json"], tmp_path)
    assert result.returncode == 2
    tools.assert_clean_error(result.stderr, "short.txt")
    assert result.stdout == ""


def test_spheres_file_checked_as_spiky(tmp_path, monkeypatch, capsys, tools):
    """1000 spheres are not a whole number of 13-sphere particles."""
    code, err = _verify(tmp_path, monkeypatch, capsys, tools.SPHERES_1000, "0.01", "1", "3", "1")
    assert code == 2
    tools.assert_clean_error(err)


@pytest.mark.parametrize("line, number", [("1 2 3", 3), ("1 2 three 30", 3), ("1 2 3 -30", 3)])
def test_malformed_positions_file(tmp_path, monkeypatch, capsys, line, number, tools):
    lines = _spiky_lines(tools)[:26]
    lines[number - 1] = line
    (tmp_path / "bad.txt").write_text("\n".join(lines) + "\n")
    code, err = _verify(tmp_path, monkeypatch, capsys, "bad.txt", "0.01", "1", "3", "1")
    assert code == 2
    tools.assert_clean_error(err, "bad.txt", f"line {number}")


def test_missing_positions_file(tmp_path, monkeypatch, capsys, tools):
    code, err = _verify(tmp_path, monkeypatch, capsys, "nowhere.txt", "0.01", "1", "3", "1")
    assert code == 2
    tools.assert_clean_error(err, "nowhere.txt")


@pytest.mark.parametrize(
    "args, name",
    [
        (["x", "1", "3", "1"], "dphi"),
        (["0", "1", "3", "1"], "dphi"),
        (["2", "1", "3", "1"], "dphi"),
        (["0.01", "s", "3", "1"], "seed"),
        (["0.01", "1", "0", "1"], "n"),
        (["0.01", "1", "3", "7"], "particle"),
        (["0.01", "1", "3", "1", "--count", "0"], "count"),
        (["0.01", "1", "3", "1", "--count", "1001"], "count"),
        (["0.01", "1", "3", "1", "--count", "many"], "count"),
    ],
)
def test_bad_arguments(tmp_path, monkeypatch, capsys, args, name, tools):
    code, err = _verify(tmp_path, monkeypatch, capsys, tools.SPIKY_1000, *args)
    assert code == 2
    line = tools.assert_clean_error(err)
    assert line.startswith(f"sdbd verify: error: {name}:"), line
