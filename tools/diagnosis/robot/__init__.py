"""Sim-to-real gap diagnosis of walking-robot run folders."""
