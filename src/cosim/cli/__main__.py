"""``python -m cosim.cli``: the command line under the console script's rules."""

import sys

from cosim.cli import main  # imports no numpy: the BLAS setting below still applies
from cosim.console import single_threaded_blas

if __name__ == "__main__":  # importing this module (e.g. walking the package) runs nothing
    single_threaded_blas()
    sys.exit(main(console=True))
