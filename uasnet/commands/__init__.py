"""One module per `uasnet` subcommand: `add_arguments` (standard library only) and `run(args)`,
which imports the work it runs when it runs."""
