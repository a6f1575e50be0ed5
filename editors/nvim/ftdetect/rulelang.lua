-- *.rl files are rule files (rulelang).
vim.filetype.add({ extension = { rl = "rulelang" } })
