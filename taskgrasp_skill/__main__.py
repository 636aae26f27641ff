"""`python -m taskgrasp_skill` runs the `taskgrasp` command line."""

import sys

from taskgrasp_skill.cli import main

sys.exit(main())
