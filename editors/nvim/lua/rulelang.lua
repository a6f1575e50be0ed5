-- Neovim (0.10+) set-up of the rulelang language server: put this folder on the runtimepath
-- and `require("rulelang").setup()` (editors/README.md). The server is the project's own
-- `rulelang lsp`, started once per project root (the folder holding rules/).
local M = {}

function M.setup(opts)
  opts = opts or {}
  vim.api.nvim_create_autocmd("FileType", {
    pattern = "rulelang",
    callback = function(ev)
      local root = vim.fs.root(ev.buf, { "rules", "pyproject.toml", ".git" }) or vim.fn.getcwd()
      local cmd = opts.cmd or { root .. "/.venv/bin/rulelang", "lsp" }
      vim.lsp.start({ name = "rulelang", cmd = cmd, root_dir = root })
    end,
  })
end

return M
