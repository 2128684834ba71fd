"""`python -m codrive_cli.cli ...`: the `codrive` command."""

from codrive_cli.cli import main

main()
