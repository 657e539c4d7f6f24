"""The app's static files (help text, logo, favicon, offline-page template), wherever sdbd runs.

The files live in the repository's top-level ``static/`` folder; an installed sdbd (wheel or
editable) carries them as the package data of ``sdbd.app.static`` (see pyproject.toml), read here through
`importlib.resources`. Run from a source tree that is not installed, the folder is found beside
``app/``.
"""

from __future__ import annotations

import base64
import mimetypes
from importlib import resources
from importlib.abc import Traversable
from pathlib import Path


def static_folder() -> Traversable:
    """The folder of the static files: the installed package data, else the source tree's."""
    try:
        return resources.files("sdbd.app.static")
    except ModuleNotFoundError:
        return Path(__file__).resolve().parent.parent / "static"


def static_file(name: str) -> Traversable:
    """One static file; `FileNotFoundError` names it when the installation lacks it."""
    path = static_folder() / name
    if not path.is_file():
        raise FileNotFoundError(f"sdbd's static file {name!r} is missing from {static_folder()}")
    return path


def read_text(name: str) -> str:
    return static_file(name).read_text(encoding="utf-8")


def data_uri(name: str) -> str:
    """The file as a ``data:`` URI (for favicons and logos embedded in pages)."""
    mime = mimetypes.guess_type(name)[0] or "application/octet-stream"
    if name.endswith(".svg"):
        mime = "image/svg+xml"
    encoded = base64.b64encode(static_file(name).read_bytes()).decode("ascii")
    return f"data:{mime};base64,{encoded}"
