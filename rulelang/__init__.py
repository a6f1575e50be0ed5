"""rulelang: traffic rules compiled to hierarchical binary Petri nets."""

__version__ = "0.1.0"
