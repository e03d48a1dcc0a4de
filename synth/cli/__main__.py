"""``python -m synth.cli``: the same as the ``synth`` console script."""

import sys

from synth.cli import main

sys.exit(main())
