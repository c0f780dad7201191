"""Sim-to-real gap diagnosis of dynamometer trial sets."""
