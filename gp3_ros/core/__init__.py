"""Shared types, configuration, errors and paths used by every part of the core."""
