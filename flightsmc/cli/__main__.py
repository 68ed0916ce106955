"""``python -m flightsmc.cli``: the ``flightsmc`` command."""

import sys

from . import main

sys.exit(main())
