"""``python -m uavcosim`` runs the command line."""

from uavcosim.cli import console

console()
