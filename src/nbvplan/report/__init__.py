"""Figures and summaries; matplotlib is imported lazily inside the functions that draw."""
