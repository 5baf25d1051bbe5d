"""Sections 6 and 7: every model and baseline scored one way, metrics, listener coupling, a head to watch."""
