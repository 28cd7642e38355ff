"""``python -m meshtwin.cli``: the same as the ``meshtwin`` command."""

import sys

from meshtwin.cli import main

sys.exit(main())
