"""Scripted opponents: one short recipe per file, registered under ``duel.agents``."""
