"""GR-MG: a multi-modal goal-conditioned policy trained on partially-annotated robot data."""

__version__ = "0.1.0"
