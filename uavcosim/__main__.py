"""``python -m uavcosim`` runs the command line."""

import sys

from uavcosim.cli import main

sys.exit(main())
