"""The language: the Lark grammar, the parser and the typed AST of rule files."""
