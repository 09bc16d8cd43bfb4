"""The modbot studio: a viser web app to assemble designs and run policies live in PyBullet.

Start it with ``modbot-serve`` (``app.serve``: the studio, or with ``--train`` the trainer). The modules, one
concern each, in dependency order:

1. ``app.options``    — what the user can pick: shipped designs, terrain specs, controllers (checkpoints, tripod),
                        and the start-up defaults.
2. ``app.state``      — pure design-editing state: a draft that may be invalid, the last valid design, mirror
                        mode, undo/redo; save-name checks and saving into ``designs/``.
3. ``app.projection`` — camera maths: world point → pixel through a client's camera (tests, benchmark).
   ``app.page``       — (3b) the tab's page script (renderer / frame-rate probe, link parameters, shortcut keys,
                        clickable diagram ports) and the light / full render.
4. ``app.scene``      — drawing into one client's scene: robot links streamed from PyBullet poses, the ghost,
                        the terrain mesh, port markers, the heightmap points.
5. ``app.sim_worker`` — (5a) one tab's simulation thread: the only thread touching its PyBullet clients and
                        robot scene nodes, fed by a command queue; real-time pacing, interpolated pose stream.
   ``app.session``    — (5b) one browser tab: editor + scene + panels + worker wired together; the session limit.
6. ``app.jobs``       — the one background training job: subprocess, progress file, cancel, checkpoints.
7. ``app.gui``        — the Design / Run / Train panels of one tab; callbacks only edit state or enqueue commands.
8. ``app.server``     — wiring: the viser server, per-client sessions, the job ticker, its options;
   ``app.serve``      — the ``modbot-serve`` entry point.
9. ``app.bench``      — ``python -m app.bench``: the live loop's figures, saved to ``bench/results/app.json``.
"""
