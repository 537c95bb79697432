"""``python -m cosim.cli``: the command line under the console script's rules."""

import sys

from cosim.cli import main, single_threaded_blas  # imports no numpy: the setting applies

if __name__ == "__main__":  # importing this module (e.g. walking the package) runs nothing
    single_threaded_blas()
    sys.exit(main(console=True))
