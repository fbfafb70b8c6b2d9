"""The `bidexhd` command line."""
