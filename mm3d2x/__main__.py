"""``python -m mm3d2x`` runs the command line."""

import sys

from .cli import run

sys.exit(run())
