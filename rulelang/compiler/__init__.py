"""The compiler: rule files resolved and lowered to nets, the generated selector, the output folder."""
