"""Allow ``python -m mk3s_control``."""

import sys

from .cli import main

sys.exit(main())
