"""``python -m sunshade`` is the ``sunshade`` command."""

import sys

from sunshade.cli import main

if __name__ == "__main__":
    sys.exit(main())
