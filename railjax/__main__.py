"""`python -m railjax ...`: the same as the `railjax` command."""

import sys

from ._cli import main

sys.exit(main())
