"""``python -m hw_bridge``."""

import sys

from .cli import main

sys.exit(main())
