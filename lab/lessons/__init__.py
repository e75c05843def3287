"""Lessons: the small worlds the notebooks teach with (toy models, rotation regression, diagrams)."""
