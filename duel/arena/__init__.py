"""Games between agents: the referee, evaluations, tournaments and their worker pool, matches, standings, paired statistics, fingerprints, duel check."""
