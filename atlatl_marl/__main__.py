"""``python -m atlatl_marl``: the ``atlatl`` command line."""

import sys

from atlatl_marl.cli import main

sys.exit(main())
