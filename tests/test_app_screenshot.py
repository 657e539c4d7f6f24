"""``sdbd screenshot`` writes a non-blank PNG of the requested size (real headless Chromium)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from sdbd.app.export import CHROMIUM

pytestmark = pytest.mark.browser
if not os.path.exists(CHROMIUM):
    pytest.skip(f"needs Debian's chromium at {CHROMIUM} (apt-get install chromium)", allow_module_level=True)

from PIL import Image

from sdbd.app.cli import main as sdbd


def _image(path) -> np.ndarray:
    with Image.open(path) as image:
        return np.asarray(image.convert("RGB"))


def _not_blank(image: np.ndarray) -> float:
    """Fraction of pixels that differ clearly from the background colour (the corner's)."""
    background = image[2, 2].astype(int)
    return float((np.abs(image.astype(int) - background).sum(axis=2) > 40).mean())


@pytest.mark.slow  # a deposition and a render, 13 s; the loaded pile's render stays quick
def test_screenshot_of_a_deposited_pile(tmp_path, capsys):
    out = tmp_path / "pile.png"
    code = sdbd(["screenshot", "--out", str(out), "--shape", "spiky", "--n", "3", "--count", "200",
                 "--seed", "1", "--width", "480", "--height", "360"])
    assert code == 0, capsys.readouterr().err
    image = _image(out)
    assert image.shape == (360, 480, 3)
    assert _not_blank(image) > 0.05
    colours = image.reshape(-1, 3)[::7]
    assert len({tuple(c // 32) for c in colours}) > 12  # many particle colours, not one grey
    assert "2600 spheres" in capsys.readouterr().out


def test_screenshot_of_a_loaded_pile_with_camera_and_colour(tmp_path, capsys):
    from sdbd.config import Config
    from sdbd.deposition import Deposition
    from sdbd.packing_files import save_pile
    from sdbd.shape_library import sphere

    deposition = Deposition(Config(shape=sphere(), count=300, seed=2))
    deposition.run()
    pile = tmp_path / "pile.npz"
    save_pile(pile, deposition.packing(), {"shape": "sphere"})
    out = tmp_path / "top.png"
    code = sdbd(["screenshot", "--out", str(out), "--load", str(pile), "--camera", "0,80,1.2",
                 "--colour", "height", "--width", "320", "--height", "240"])
    assert code == 0, capsys.readouterr().err
    image = _image(out)
    assert image.shape == (240, 320, 3)
    assert _not_blank(image) > 0.05


def test_bad_camera_is_a_clean_error(tmp_path, capsys):
    code = sdbd(["screenshot", "--out", str(tmp_path / "x.png"), "--count", "5", "--camera", "up"])
    assert code == 2
    err = capsys.readouterr().err
    assert "camera" in err and "Traceback" not in err
    assert not (tmp_path / "x.png").exists()


@pytest.mark.parametrize("out", ["/proc/sdbd.png", "{tmp}"])
def test_an_output_that_cannot_be_written_is_refused_before_the_pile(tmp_path, capsys, monkeypatch, out):
    from sdbd import deposition

    def no_pile(*args, **kwargs):
        raise AssertionError("the pile was deposited before the output was tried")

    monkeypatch.setattr(deposition, "Deposition", no_pile)
    code = sdbd(["screenshot", "--out", out.format(tmp=tmp_path), "--count", "5"])
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "out" in lines[0] and "Traceback" not in lines[0]
