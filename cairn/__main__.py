"""``python -m cairn``: the ``cairn`` command line."""

import sys

from cairn.cli import main

sys.exit(main())
