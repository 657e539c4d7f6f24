"""``python -m sdbd.app``: the browser app with its defaults (same as ``sdbd serve``).

``python -m sdbd.app --port 9000`` passes serve options; ``python -m sdbd.app screenshot ...`` also works.
"""

import sys

from .cli import main

argv = sys.argv[1:]
if not argv or argv[0] not in ("serve", "screenshot", "-h", "--help"):
    argv = ["serve", *argv]
sys.exit(main(argv))
