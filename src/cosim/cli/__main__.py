"""``python -m cosim.cli``: the command line under the console script's rules."""

import sys

from cosim.cli import main

if __name__ == "__main__":  # importing this module (e.g. walking the package) runs nothing
    sys.exit(main(console=True))
