"""``python -m flexauto.cli``."""

import sys

from flexauto.cli import main

sys.exit(main())
