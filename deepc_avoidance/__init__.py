"""Reactive obstacle avoidance for AUVs: geometric gradient lines (Eichhorn, IFAC 2005)."""

__version__ = '0.1.0'
