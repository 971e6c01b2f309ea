"""Generators of the documents under docs/ (each document names the command that rebuilds it)."""
