"""``python -m mcserver``."""

import sys

from .cli import main

sys.exit(main())
