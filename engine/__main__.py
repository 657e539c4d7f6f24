"""``python -m sdbd`` is the ``sdbd`` command (the console script's entry point, `sdbd.app.cli`).

The process entry point, not part of the engine's library: it is the one engine file that names
the app, which adds ``serve`` and ``screenshot`` to the engine's sub-commands.
"""

import sys

from .app.cli import main

sys.exit(main())
