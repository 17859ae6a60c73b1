"""Rigid-hand modules: tactile in-hand writing and grasp adaptation."""
