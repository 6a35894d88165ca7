"""Learned controllers: the PG-option hierarchy and its baselines, in three rooms.

- ``agents/options.py``, ``option_names.py``: the method as data (the four options' situations, rewards,
  ends and terminal values);
- ``agents/policies/``: what flies a trained controller (plug-ins ``option-XX``, ``rule_option``,
  ``pg_option``, ``egreedy_option``, ``flat_sac``, ``flat_ppo``, ``sb3``) and their files;
- ``agents/envs/``: the learners' views of the batch core;
- ``agents/train/``: the trainers (``duel train ...``), one file each, on ``train/loop.py``.

Nothing is imported here: ``duel --help`` loads ``duel_agents.train.cli`` and must start without torch.
Modules that use torch import it through :mod:`duel_agents.torch_threads`.
"""
