"""Agents that drive the world without a learned policy (SUMO autopilot, random)."""
