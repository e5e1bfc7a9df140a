"""``python -m bipedrl``: the command line."""

import sys

from bipedrl.cli import main

sys.exit(main())
