"""Replay of recordings, simulation, import of public datasets, evaluation."""
