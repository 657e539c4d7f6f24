"""sdbd's browser app: a live pile streamed to viser, controls, figures, descent replays, exports.

Modules: `server` (the wiring: `App`, ``serve``), `settings` (the run settings, one model for
the page, ``serve``, ``screenshot`` and ``deposit``), `settings_form` (the page's fields of the
settings), `gui` (panels; owns the handles), `pile_view` (the pile shown and what it came
from), `run` (run control, the publisher, the status panel), `analyst` (the figures' thread),
`figures` (the live figures and their words, pure), `camera` (presets, following the top),
`framing` (camera poses, pure), `colours` (colour modes and legends, pure), `scene` (chunked
sphere streaming, the cell, an uploaded particle's preview), `selection` (click a sphere to
select its particle), `replay_control` (the replay in the app), `replay` (event stepping, no
viser), `replay_scene` (the replay's scene nodes), `worker` (the engine thread), `export`
(headless screenshot, offline HTML, the app's downloads), `upload_files` (what an uploaded file
becomes), `upload_guard` (upload limits), `cli` (the ``sdbd`` command), `assets` (static files).
"""
