"""``python -m dcoc``: the ``dcoc`` command."""

import sys

from .cli import main

sys.exit(main())
