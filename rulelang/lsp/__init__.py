"""The language server of the rule language (`rulelang lsp`): documents, features, the server."""
