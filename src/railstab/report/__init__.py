"""Presentation: the engineer's tables, JSON and CSV, progress bars."""
