"""Experiments: each a function that takes a config and an output directory and returns a summary."""
