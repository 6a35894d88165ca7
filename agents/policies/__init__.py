"""The policies' room: what flies a trained controller in a game (the option policies, the hierarchy and its
choosers, the PG-option selector, the flat PPO and SB3 plug-ins) and the files they are saved in, data only."""
