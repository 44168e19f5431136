"""The ``ppcdm`` command line: argument parsing and one module per subcommand."""
