"""torch, held to duel's one thread policy (:mod:`duel.threads`) as soon as any module here uses it.

Every module of ``duel_agents`` imports torch as ``from duel_agents.torch_threads import torch``.
"""

import torch

from duel.errors import DuelError
from duel.threads import threads

try:
    torch.set_num_threads(threads())
except DuelError:
    pass  # a bad DUEL_THREADS: the duel command reports it in one line when it reads the setting
