"""``python -m fgrasp_app ...``: the ``fgrasp`` command without its installed script."""

import sys

from .cli import main

sys.exit(main())
