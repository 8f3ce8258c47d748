"""Allow ``python -m mk3s_control``."""

import sys

from mk3s_control.cli.app import main

sys.exit(main())
