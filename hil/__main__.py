"""`python -m hil` is the `hil` command (plugins register on hil.cli, imported once)."""

import sys

from hil.cli import main

sys.exit(main())
