"""`python -m agents --id N ...` is `shoal agent --id N ...`."""

import sys

from shoal.cli import main

sys.exit(main(["agent", *sys.argv[1:]]))
