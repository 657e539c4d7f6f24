"""How a big pile is shown: server time to stream, bytes per sphere, headless Chromium's time to
draw it, and the time of one frame, with and without the level of detail (old chunks as sphere
points).

    python benchmarks/app_scale.py [--spheres 1000000] [--budget 400000|none] [--timeout 600]

The pile is synthetic (radius 30 spheres placed at random in the 3000 x 3000 cell up to the
height a packing fraction of 0.6 gives: 21 000 for 10^6 spheres): drawing cost depends on the
number of spheres, not on where they are. Server side: the time to append the spheres to the
streamer and queue every chunk, and the bytes of the arrays queued (viser sends numpy arrays as
raw binary buffers, so they are the message's bulk). Client side (Debian's /usr/bin/chromium,
software WebGL: SwiftShader): the time from opening the page until two small renders in a row
agree (the scene is drawn), and the page's main-thread stalls meanwhile (the longest wait for a
trivial ``page.evaluate``), then the time of one frame of the framed pile at the full pixel
ratio (three frames drawn and waited for, static/view.js's ``measure``), and of each frame drawn
as the camera turns in 12 steps, which static/view.js draws at a pixel ratio that keeps them
near its budget (~0.2 s): the figures the sphere budget of a browser without a GPU
(`sdbd.app.run.SOFTWARE_SPHERE_BUDGET`) and that frame budget are chosen by.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import threading
import time

import numpy as np


def pile(spheres: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    radius, side, phi = 30.0, 3000.0, 0.6
    height = spheres * 4.0 / 3.0 * math.pi * radius**3 / (phi * side * side)
    centres = np.column_stack([rng.uniform(0, side, spheres), rng.uniform(0, side, spheres),
                               np.sort(rng.uniform(radius, height, spheres))])
    return centres, np.full(spheres, radius), np.arange(spheres) // 13


class Bytes:
    """Counts the bytes of numpy arrays in the messages the server queues."""

    def __init__(self, server) -> None:
        self.total = 0
        self.messages = 0
        inner = server._websock_server.queue_message

        def queue(message) -> None:
            self.messages += 1
            for value in vars(message).values():
                for item in (vars(value).values() if hasattr(value, "__dict__") else [value]):
                    if isinstance(item, np.ndarray):
                        self.total += item.nbytes
            inner(message)

        server._websock_server.queue_message = queue


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spheres", type=int, default=1_000_000)
    parser.add_argument("--budget", default="400000", help="spheres drawn as meshes at most, or 'none'")
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds to wait for the browser")
    parser.add_argument("--no-browser", action="store_true")
    args = parser.parse_args()
    budget = None if args.budget == "none" else int(args.budget)

    import viser
    from playwright.sync_api import sync_playwright

    from sdbd.app import assets
    from sdbd.app.export import CHROMIUM, configure_for_export, free_port, render
    from sdbd.app.framing import frame_pile
    from sdbd.app.gui import run_javascript
    from sdbd.app.scene import CellOutline, SphereStreamer

    centres, radii, particle = pile(args.spheres)
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    configure_for_export(server)
    run_javascript(server, assets.read_text("view.js"))  # as the app: sphere points shaded as spheres
    counted = Bytes(server)
    t0 = time.perf_counter()
    streamer = SphereStreamer(server, "/pile", sphere_budget=budget)
    streamer.append(centres, radii, particle)
    streamer.flush()
    t1 = time.perf_counter()
    top = float(centres[:, 2].max() + 30)
    CellOutline(server, (3000.0, 3000.0), top)
    view = frame_pile((3000.0, 3000.0), top, aspect=4 / 3)
    points = sum(1 for c in streamer._chunks if c.impostors)
    print(f"{args.spheres:,} spheres, budget {budget}: {streamer.n_chunks} chunks ({points} as sphere points); "
          f"server: {t1 - t0:.2f} s to stream, {counted.total / args.spheres:.1f} bytes per sphere "
          f"({counted.total / 1e6:.1f} MB in {counted.messages} messages)", flush=True)
    if args.no_browser:
        server.stop()
        return

    flags = ["--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=flags)
        page = browser.new_page(viewport={"width": 800, "height": 600})
        drawn: dict = {}

        def wait_drawn(client) -> None:
            previous = None
            try:
                while True:
                    image = render(client, view, 80, 60, timeout=args.timeout).astype(int)
                    drawn.setdefault("first", time.perf_counter())
                    if previous is not None and np.abs(image - previous).max() <= 2 and (image != image[0, 0]).any():
                        drawn["done"] = time.perf_counter()
                        return
                    previous = image
            except Exception as error:  # a timeout
                drawn["error"] = repr(error)

        t2 = time.perf_counter()
        page.goto(f"http://127.0.0.1:{server.get_port()}/")
        stalls = []
        thread = None
        while time.perf_counter() - t2 < args.timeout and "done" not in drawn and "error" not in drawn:
            if thread is None and server.get_clients():
                client = next(iter(server.get_clients().values()))
                thread = threading.Thread(target=wait_drawn, args=(client,), daemon=True)
                thread.start()
            s = time.perf_counter()
            page.evaluate("1")
            stalls.append(time.perf_counter() - s)
            time.sleep(0.5)
        if "done" in drawn:
            print(f"client: drawn after {drawn['done'] - t2:.1f} s (first preview after {drawn['first'] - t2:.1f} s); "
                  f"longest main-thread stall {max(stalls):.2f} s over {len(stalls)} probes", flush=True)
            client = next(iter(server.get_clients().values()))
            client.camera.position, client.camera.look_at = tuple(view.position), tuple(view.look_at)
            time.sleep(2.0)
            frames = page.evaluate("window.__sdbdView.measure(3, 1)")
            print(f"client: one frame of the framed pile (800 x 600, the full pixel ratio) takes {min(frames) / 1000:.2f} s "
                  f"(3 frames: {', '.join(f'{t / 1000:.2f}' for t in frames)} s)", flush=True)
            moving = []  # (seconds, pixel ratio) of the frames drawn as the camera turns
            for step in range(12):
                drawn = page.evaluate("window.__sdbdView.drawn")
                angle = 0.05 * (step + 1)
                offset = np.asarray(view.position) - np.asarray(view.look_at)
                turned = np.array([offset[0] * math.cos(angle) - offset[1] * math.sin(angle),
                                   offset[0] * math.sin(angle) + offset[1] * math.cos(angle), offset[2]])
                client.camera.position = tuple(np.asarray(view.look_at) + turned)
                end = time.perf_counter() + 30
                while page.evaluate("window.__sdbdView.drawn") == drawn and time.perf_counter() < end:
                    time.sleep(0.02)
                moving.append(page.evaluate("[window.__sdbdView.lastMs, window.__sdbdView.ratio]"))
            settled = moving[4:]  # after the pixel ratio has adapted
            print(f"client: frames drawn as the camera turns (12 steps): "
                  f"{', '.join(f'{t / 1000:.2f} s at {r:.2f}' for t, r in moving)}; "
                  f"median of the last 8: {np.median([t for t, _ in settled]) / 1000:.2f} s at pixel ratio "
                  f"{np.median([r for _, r in settled]):.2f}", flush=True)
        else:
            print(f"client: not drawn within {args.timeout:.0f} s ({drawn.get('error', 'still loading')}); "
                  f"longest main-thread stall {max(stalls):.2f} s", flush=True)
        browser.close()
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


if __name__ == "__main__":
    main()
