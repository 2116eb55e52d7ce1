"""`python -m walker.cli`: the `walker` command."""

from walker.cli.app import main

main()
