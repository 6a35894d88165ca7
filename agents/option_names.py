"""The names the hierarchy's parts go by: its options, what a policy reads, the reward sets.

Apart from :mod:`duel_agents.options`, which defines what they mean, so that the command line
(``duel train option AG``) can offer them without importing the simulation.
"""

NAMES = ("AG", "QE", "SC", "QP")
"""The paper's four options: advantage game, quick escape, situation change, quick pursuit."""
STATES = ("relative", "eq6", "heading")
"""What a policy reads (see :func:`duel_agents.options.option_observation`)."""
REWARD_SETS = ("paper", "corrected")
"""The options' per-step rewards: as the paper prints them, or corrected (docs/pg_option.md)."""
