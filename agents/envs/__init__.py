"""The learners' envs, each a :class:`duel.envs.batch.LearnerGames` (the batch core seen from its learner): the
whole game or an option's task as PPO learns it (:mod:`duel_agents.envs.game_env`), one option's task for SAC
(:mod:`duel_agents.envs.option_env`), the selector's semi-Markov view of a game
(:mod:`duel_agents.envs.selector_env`); and SuperSuit's vector env over the ParallelEnv."""
