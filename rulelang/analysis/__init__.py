"""Analysis of nets: state space, the checker, declared properties, guard logic and SARIF."""
