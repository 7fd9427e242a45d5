"""The command line: the typer app, its option types, one module per command group, and the
process-wide runtime policies of a command."""
