// The VS Code client of `rulelang lsp`: starts the server over stdio for *.rl files.
// Everything the editor shows (diagnostics, hover, definitions, completion, symbols, rename)
// comes from the server; this file only starts it.
const path = require("path");
const vscode = require("vscode");
const { LanguageClient } = require("vscode-languageclient/node");

let client;

function activate(context) {
  const folder = vscode.workspace.workspaceFolders?.[0]?.uri.fsPath ?? process.cwd();
  const [command, ...args] = vscode.workspace.getConfiguration("rulelang").get("server.command");
  const exe = path.isAbsolute(command) || !command.includes("/") ? command : path.join(folder, command);
  client = new LanguageClient("rulelang", "rulelang",
    { command: exe, args, options: { cwd: folder } },
    { documentSelector: [{ scheme: "file", language: "rulelang" }] });
  context.subscriptions.push({ dispose: () => client && client.stop() });
  return client.start();
}

function deactivate() {
  return client ? client.stop() : undefined;
}

module.exports = { activate, deactivate };
