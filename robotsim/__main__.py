"""`python -m robotsim ...` is the `robotsim` command."""

import sys

from .cli import main

sys.exit(main())
