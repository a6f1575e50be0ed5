"""Tools for people: net diagrams, the review site, run timelines and the monitor."""
