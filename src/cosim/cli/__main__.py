"""``python -m cosim.cli``: the command line under the console script's rules."""

import sys

from cosim.cli import main

sys.exit(main(console=True))
