"""Figures of simulation results (matplotlib, Agg backend; no display needed).

Plot functions only read result objects: nothing else in the package imports
this module, so the simulator never pulls in matplotlib.
"""

from .encounter import plot_encounter

__all__ = ["plot_encounter"]
