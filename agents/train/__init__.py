"""The trainers' room: :mod:`duel_agents.train.loop` holds what every trainer shares (resume, Ctrl-C and
SIGTERM, progress in env steps, TensorBoard, evaluation cadence, keep-best, provenance); each other
module is one trainer: a config dataclass and a ``train()`` read top to bottom."""
