"""sdbd's browser app: a live pile streamed to viser, controls, figures, descent replays, exports.

Modules: `server` (start-up, wiring, publisher and analyst threads), `run` (run control and the
status panel), `figures` (the live figures and their words, pure), `camera` (presets, framing,
following the top), `replay_control` (the replay in the app), `replay` (event stepping, no
viser), `selection` (click a sphere to select its particle), `gui` (panels; owns the handles),
`scene` (chunked sphere streaming, level of detail, colour maps and legends, camera
framing), `replay_scene` (the replay's scene nodes), `worker` (the engine
thread), `export` (headless screenshot, offline HTML, the app's downloads), `cli` (the ``sdbd``
command), `uploads` (upload limits), `assets` (static files).
"""
