"""The trainers' room: :mod:`~duel_agents.train.config` (the settings every trainer shares) and
:mod:`~duel_agents.train.loop` (resume, Ctrl-C and SIGTERM, progress, TensorBoard, cadence, keep-best,
provenance) hold what every trainer stands on, :mod:`~duel_agents.train.opponents` and
:mod:`~duel_agents.train.scores` what several share; each trainer is one module (a config dataclass and a
``train()`` read top to bottom) importing no other trainer, and only the pipeline and ``duel exploit`` compose
them."""
