"""The ``mpo`` command line, one module per subcommand group."""
