"""``python -m narmax.cli``: the ``narmax`` command line."""

import sys

from . import main

sys.exit(main())
