"""``python -m persistmon.cli``, as ``python -m persistmon``."""

import sys

from .app import main

sys.exit(main())
