"""The learners' envs: one option's task (:mod:`duel_agents.envs.option_env`), the selector's semi-Markov view of a
game (:mod:`duel_agents.envs.selector_env`) and SuperSuit's vector env over the ParallelEnv, each on the batch core."""
