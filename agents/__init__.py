"""Learned controllers (the PG-option hierarchy and its baselines) live here."""

import torch

from duel.errors import DuelError
from duel.threads import threads

try:
    torch.set_num_threads(threads())  # duel's one thread policy (duel.threads) holds for torch too
except DuelError:
    pass  # a bad DUEL_THREADS: the duel command reports it in one line when it reads the setting
