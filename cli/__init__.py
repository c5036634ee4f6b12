"""The command line: the click commands and nothing else (cli/README.md)."""
