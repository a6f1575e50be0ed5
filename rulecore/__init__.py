"""The shared core: the net model, its PNML form and bindings, diagnostics and their texts.

Both sides import it: the rule tools (`rulelang`) and the executive (`dispatcher`). It imports
neither.
"""

__version__ = "0.1.0"
