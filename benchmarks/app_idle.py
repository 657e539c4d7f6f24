"""What an idle page costs: the CPU of headless Chromium (software WebGL) and of the server over a
window in which nothing changes, the default pile shown; and how fast a GUI event is answered.

    python benchmarks/app_idle.py [--python PYTHON ...] [--count 4000] [--settle 180] [--seconds 60]
    python benchmarks/app_idle.py --python /path/to/main-venv/bin/python --python /path/to/this-venv/bin/python
    python benchmarks/app_idle.py --respond --count 8000       # GUI event at 10^5 spheres

Each ``--python`` is an interpreter with an sdbd installed (a venv with a checkout installed
editable, e.g. a worktree of main for the code before a change); by default this one. For each,
in turn: ``PYTHON -m sdbd serve --port P --count N`` (spiky n = 3 on the 3000 x 3000 cell, seed
1: the default pile at 4000), until it prints that the pile is done; then Debian's
``/usr/bin/chromium`` opens the page (headless, SwiftShader, the flags of ``sdbd screenshot``),
``--settle`` seconds for the scene to arrive and be drawn, then ``--seconds`` seconds of nothing:
the CPU seconds (user + system, psutil) of every Chromium process (the GPU process apart: it
draws the frames) and of the server over that window, as cores used (CPU seconds per second).

``--respond`` (this interpreter's sdbd only, playwright): after the settle time, the page's
*Colour* dropdown is set to *by height* and the time until the page's legend shows the height
colour bar is the GUI event's answer time, measured ``--repeats`` times alternating with *by
particle*.

The machine must be quiet: the figures are the CPU the page takes, and another job's load
changes how long software WebGL takes per frame.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars", "--mute-audio", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class Server:
    """``PYTHON -m sdbd serve`` in a subprocess; `done` is set when it says the pile is done."""

    def __init__(self, python: str, count: int) -> None:
        self.port = free_port()
        self.done = threading.Event()
        self.lines: list[str] = []
        self.process = subprocess.Popen(
            [python, "-m", "sdbd", "serve", "--port", str(self.port), "--count", str(count)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tempfile.gettempdir())
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.process.stdout:
            self.lines.append(line.rstrip())
            if "pile done" in line:
                self.done.set()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/"

    def stop(self) -> None:
        self.process.send_signal(signal.SIGINT)
        try:
            self.process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.process.kill()


def cpu_seconds(processes) -> float:
    import psutil

    total = 0.0
    for process in processes:
        try:
            times = process.cpu_times()
            total += times.user + times.system
        except psutil.NoSuchProcess:
            pass
    return total


def chromium_tree(root):
    """(the GPU process, the other Chromium processes) of the browser started as ``root``."""
    everyone = [root, *root.children(recursive=True)]
    gpu = [p for p in everyone if "--type=gpu-process" in " ".join(p.cmdline())]
    return gpu, [p for p in everyone if p not in gpu]


def idle_cost(python: str, count: int, settle: float, seconds: float, timeout: float) -> dict:
    import psutil

    server = Server(python, count)
    profile = tempfile.mkdtemp(prefix="sdbd-idle-")
    browser = None
    try:
        if not server.done.wait(timeout):
            raise TimeoutError(f"{python}: the pile was not done within {timeout:g} s:\n" + "\n".join(server.lines))
        browser = subprocess.Popen([CHROMIUM, *FLAGS, f"--user-data-dir={profile}", "--window-size=1280,800", server.url],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(settle)
        root = psutil.Process(browser.pid)
        gpu, others = chromium_tree(root)
        serving = psutil.Process(server.process.pid)
        before = (cpu_seconds(gpu), cpu_seconds(others), cpu_seconds([serving]))
        t0 = time.monotonic()
        time.sleep(seconds)
        gpu, others = chromium_tree(root)
        after = (cpu_seconds(gpu), cpu_seconds(others), cpu_seconds([serving]))
        wall = time.monotonic() - t0
    finally:
        if browser is not None:
            browser.terminate()
            browser.wait(timeout=30)
        server.stop()
        shutil.rmtree(profile, ignore_errors=True)
    return {"gpu": (after[0] - before[0]) / wall, "chromium, other": (after[1] - before[1]) / wall,
            "server": (after[2] - before[2]) / wall}


def respond(count: int, settle: float, repeats: int, timeout: float) -> list[float]:
    """Seconds from choosing a colour mode in the page until its legend shows it."""
    from playwright.sync_api import sync_playwright

    server = Server(sys.executable, count)
    try:
        if not server.done.wait(timeout):
            raise TimeoutError("the pile was not done in time:\n" + "\n".join(server.lines))
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS[1:])
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(server.url)
            page.get_by_role("button", name="Start new pile").wait_for(timeout=timeout * 1000)
            time.sleep(settle)
            times = []
            for k in range(repeats):
                label, words = ("by height", "height z") if k % 2 == 0 else ("by particle", "one colour per particle")
                t0 = time.monotonic()
                page.get_by_label("Colour").first.click(timeout=timeout * 1000)
                page.get_by_role("option", name=label).click(timeout=timeout * 1000)
                page.get_by_text(words, exact=False).first.wait_for(timeout=timeout * 1000)
                times.append(time.monotonic() - t0)
            browser.close()
    finally:
        server.stop()
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--python", action="append", help="an interpreter with sdbd installed (repeat; default: this one)")
    parser.add_argument("--count", type=int, default=4000, help="particles of the pile (spiky n = 3; default 4000)")
    parser.add_argument("--settle", type=float, default=180.0, help="seconds for the page to load and draw the pile")
    parser.add_argument("--seconds", type=float, default=60.0, help="seconds of the idle window")
    parser.add_argument("--timeout", type=float, default=1200.0, help="seconds to wait for the pile")
    parser.add_argument("--respond", action="store_true", help="measure the GUI event answer time instead")
    parser.add_argument("--repeats", type=int, default=6, help="GUI events (--respond)")
    args = parser.parse_args()
    if not os.path.exists(CHROMIUM):
        sys.exit(f"needs Debian's chromium at {CHROMIUM}")
    if args.respond:
        times = respond(args.count, args.settle, args.repeats, args.timeout)
        print(f"GUI event answered in (s): {', '.join(f'{t:.2f}' for t in times)}; "
              f"median {sorted(times)[len(times) // 2]:.2f}, {args.count} particles")
        return
    for python in args.python or [sys.executable]:
        cost = idle_cost(python, args.count, args.settle, args.seconds, args.timeout)
        print(f"{python}: idle {args.seconds:g} s, {args.count} particles: "
              + ", ".join(f"{name} {value:.3f} cores" for name, value in cost.items()), flush=True)


if __name__ == "__main__":
    main()
