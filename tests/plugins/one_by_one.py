"""The shipped opponents without act_batch: the faces then fly one instance per game through act alone."""

from duel_opponents.evade import Evade
from duel_opponents.scripted import Scripted


class OneByOne:
    def __init__(self, inner):
        self.inner = inner

    def reset(self, side, seed):
        if hasattr(self.inner, "reset"):
            self.inner.reset(side, seed)

    def act(self, obs, info):
        return self.inner.act(obs, info)


def scripted(**params):
    return OneByOne(Scripted(**params))


def evade(**params):
    return OneByOne(Evade(**params))
