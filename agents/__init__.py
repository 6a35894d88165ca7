"""Learned controllers (the PG-option hierarchy and its baselines) live here."""
