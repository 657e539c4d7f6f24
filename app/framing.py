"""Camera framing: poses that frame a cell, a pile or a set of points; pure geometry, no viser.

viser cameras follow the OpenCV convention (+z forward, +y down, +x right). Inputs are in engine
units, views in scene units (`UNIT` per engine unit: the scene is drawn in sphere diameters,
which suits viser's camera defaults; the render camera of ``get_render`` clips beyond 1000
units). The control panel covers the right of the window (`panel_fraction`); framed views put
the pile in the part it leaves free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Scene units per engine unit.
UNIT = 1.0 / 60.0
#: Pixels at the right of the window that viser's control panel covers (``control_width``
#: "medium": 20 em of 16 px, and its margin).
PANEL_PIXELS = 336
#: Margin of the framed pile (a fraction of the half-size): room for the title bar at the top.
TITLEBAR_MARGIN = 0.12
#: Window width assumed before a browser reports its own.
DEFAULT_WIDTH = 1280
#: (azimuth, elevation) in degrees of the camera presets; "follow" is the isometric view that
#: follows the pile's top.
PRESETS = {"top": (0.0, 89.0), "side": (0.0, 4.0), "isometric": (35.0, 22.0), "follow": (35.0, 22.0)}


def panel_fraction(width: float | None) -> float:
    """Fraction of a window ``width`` pixels wide that the control panel covers."""
    return min(0.45, PANEL_PIXELS / float(width or DEFAULT_WIDTH))


def look_at_wxyz(position: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Quaternion (w, x, y, z) of a viser camera at ``position`` looking at ``target``.

    viser cameras follow the OpenCV convention: +z forward, +y down, +x right.
    """
    forward = np.asarray(target, dtype=np.float64) - np.asarray(position, dtype=np.float64)
    forward /= np.linalg.norm(forward)
    up = np.asarray(up, dtype=np.float64)
    down = -(up - np.dot(up, forward) * forward)
    if np.linalg.norm(down) < 1e-9:  # looking straight along up: pick any down
        down = np.array([0.0, -1.0, 0.0]) - np.dot([0.0, -1.0, 0.0], forward) * forward
    down /= np.linalg.norm(down)
    right = np.cross(down, forward)
    matrix = np.stack([right, down, forward], axis=1)
    return _quaternion_from_matrix(matrix)


def _quaternion_from_matrix(m: np.ndarray) -> np.ndarray:
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    return q / np.linalg.norm(q)


@dataclass(frozen=True)
class CameraView:
    """A camera pose: position, target, orientation (w, x, y, z) and vertical field of view."""

    position: np.ndarray
    look_at: np.ndarray
    wxyz: np.ndarray
    fov: float


def frame_points(points: np.ndarray, *, azimuth: float = 35.0, elevation: float = 30.0,
                 distance: float, fov: float = math.radians(32.0), aspect: float = 16 / 10,
                 offset: float = 0.0, unit: float = UNIT) -> CameraView:
    """A camera ``distance`` (engine units) from the centre of ``points`` (N, 3), which appears
    centred in the part of the view left of ``offset`` (the fraction of the width a GUI panel
    covers at the right)."""
    target = 0.5 * (np.min(points, axis=0) + np.max(points, axis=0))
    az, el = math.radians(azimuth), math.radians(elevation)
    back = np.array([math.sin(az) * math.cos(el), -math.cos(az) * math.cos(el), math.sin(el)])
    right = np.array([math.cos(az), math.sin(az), 0.0])
    position = target + distance * back
    shift = distance * offset * math.tan(fov / 2) * aspect * right
    position, target = (position + shift) * unit, (target + shift) * unit
    return CameraView(position, target, look_at_wxyz(position, target), fov)


def frame_pile(
    box: tuple[float, float],
    top: float,
    *,
    aspect: float = 4.0 / 3.0,
    fov: float = math.radians(32.0),
    azimuth: float = 35.0,
    elevation: float = 22.0,
    zoom: float = 1.0,
    margin: float = 0.06,
    offset: float = 0.0,
    unit: float = UNIT,
    include: np.ndarray | None = None,
) -> CameraView:
    """A camera that frames the whole cell ``[0, Lx] x [0, Ly] x [0, top]`` and the points
    ``include`` ((M, 3), engine units: e.g. the corners of a preview beside the cell).

    The camera looks from ``azimuth`` (degrees; 0 looks from the cell's -y side towards +y,
    positive turns towards +x) and ``elevation`` (degrees above the horizon), at the distance where
    the cell's eight corners just fit the view with ``margin`` (a fraction of the half-size) to
    spare, and shifts the target so the cell is centred on screen, or in the part of it left of
    ``offset`` (the fraction of the width a GUI panel covers at the right); ``zoom > 1`` moves
    closer.
    Input in engine units, the view in scene units (``unit``).
    """
    lx, ly = box
    top = max(float(top), 0.05 * min(lx, ly))
    corners = np.array([[x, y, z] for x in (0.0, lx) for y in (0.0, ly) for z in (0.0, top)])
    if include is not None and len(include):
        corners = np.concatenate([corners, np.asarray(include, dtype=np.float64).reshape(-1, 3)])
    az, el = math.radians(azimuth), math.radians(elevation)
    back = np.array([math.sin(az) * math.cos(el), -math.cos(az) * math.cos(el), math.sin(el)])
    forward = -back
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right = right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-9 else np.array([1.0, 0.0, 0.0])
    up = np.cross(right, forward)
    tan_v = math.tan(fov / 2) * (1.0 - margin)
    tan_h = math.tan(fov / 2) * aspect * (1.0 - margin) * (1.0 - offset)
    target = corners.mean(axis=0)
    distance = 1.0
    for _ in range(24):  # fit the distance, then centre the projected cell; repeat
        relative = corners - target
        along = relative @ forward
        sideways, upward = relative @ right, relative @ up
        # corner k fits when |sideways| <= tan_h (distance + along) and likewise upward
        distance = float(np.max(np.maximum(np.abs(sideways) / tan_h, np.abs(upward) / tan_v) - along))
        depth = distance + along
        u, v = sideways / depth, upward / depth
        shift_u = 0.5 * (u.max() + u.min())
        shift_v = 0.5 * (v.max() + v.min())
        target = target + distance * (shift_u * right + shift_v * up)
    distance /= max(zoom, 1e-6)
    target = target + distance * offset * tan_h / (1.0 - offset) * right  # pile left of centre
    position = (target - distance * forward) * unit
    target = target * unit
    return CameraView(position, target, look_at_wxyz(position, target), fov)
