"""Baselines that predict beams without a digital twin."""
