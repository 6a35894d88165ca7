"""The faces on the core: the PettingZoo ParallelEnv, the batch env, duel/Duel-v0 and its vector and SB3 forms, rendering."""
