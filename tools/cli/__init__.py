"""The `mckibben` command line: one module per command (parse, call the library, print)."""
