"""`python -m mjhop.cli`: the `mjhop` command."""

from mjhop.cli import main

main()
