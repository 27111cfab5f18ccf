"""Estimate the solid angle of the sun from a linear photo of a shadow."""
__version__ = "0.1.0"
