"""The `pa-bicoop` command line: one module per subcommand group."""
