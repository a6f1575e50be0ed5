"""rulelang: traffic rules compiled to hierarchical binary Petri nets, checked and reviewed.

Stages, each a subpackage importing only earlier ones: `language` (grammar, parser, AST),
`compiler` (lowering, selector, output folder), `analysis` (state space, checker, properties,
guards, SARIF), `tools` (diagram, review, timeline, monitor) and `cli` (one module per
subcommand). The net model and formats they share live in `rulecore`.
"""

from rulecore import __version__

__all__ = ["__version__"]
