"""Luminaire models: one interface, one implementation per kind."""
