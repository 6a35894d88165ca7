"""Learned controllers (the PG-option hierarchy and its baselines) live here.

Nothing is imported here: ``duel --help`` loads ``agents.cli`` and must start without torch.
Modules that use torch import it through :mod:`agents.torch_threads`.
"""
