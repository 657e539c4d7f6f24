"""Stand-ins for viser's server, scene, clients and the app's GUI: the app's controllers tested
without a server or a browser. Each records what it was asked to do."""

from __future__ import annotations

import contextlib
import types

import numpy as np


class Handle:
    """A scene node or GUI handle: keeps the properties assigned to it, and whether it was removed."""

    def __init__(self, kind: str, name: str, **props) -> None:
        self.__dict__.update(kind=kind, name=name, removed=False, clicks=[], **props)

    def remove(self) -> None:
        self.removed = True

    def on_click(self, callback) -> None:
        self.clicks.append(callback)


class FakeScene:
    """``server.scene``: every ``add_*`` call makes a `Handle` with the call's keywords."""

    def __init__(self) -> None:
        self.nodes: dict[str, Handle] = {}

    def __getattr__(self, method: str):
        if not method.startswith("add_"):
            raise AttributeError(method)

        def add(name, *args, **kwargs):
            handle = Handle(method[4:], name, args=args, **kwargs)
            self.nodes[name] = handle
            return handle

        return add

    def shown(self, prefix: str = "") -> dict[str, Handle]:
        return {name: h for name, h in self.nodes.items() if name.startswith(prefix) and not h.removed}


class FakeServer:
    """A viser server's scene, ``atomic`` and initial camera."""

    def __init__(self) -> None:
        self.scene = FakeScene()
        self.initial_camera = types.SimpleNamespace(position=(0.0, 0.0, 1.0), look_at=(0.0, 0.0, 0.0),
                                                    near=0.01, far=1000.0, up=(0, 0, 1), fov=0.5)

    @contextlib.contextmanager
    def atomic(self):
        yield


class FakeCamera:
    def __init__(self) -> None:
        self.position = np.array([1.0, 2.0, 3.0])
        self.look_at = np.zeros(3)
        self.up_direction = (0.0, 0.0, 1.0)
        self.image_width, self.image_height = 1280, 800
        self.updates = []

    def on_update(self, callback) -> None:
        self.updates.append(callback)


class FakeClient:
    _ids = iter(range(1, 10_000))

    def __init__(self) -> None:
        self.client_id = next(self._ids)
        self.camera = FakeCamera()
        self.camera.client = self

    @contextlib.contextmanager
    def atomic(self):
        yield


class Recorder:
    """Any method call is recorded as ``(name, args)``; ``returns`` gives some methods a value."""

    def __init__(self, **returns) -> None:
        self.calls: list[tuple[str, tuple]] = []
        self._returns = returns

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)

        def call(*args, **kwargs):
            self.calls.append((name, args))
            value = self._returns.get(name)
            return value() if callable(value) else value

        return call

    def said(self, name: str) -> list[tuple]:
        return [args for called, args in self.calls if called == name]
