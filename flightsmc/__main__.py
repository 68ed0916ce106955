"""``python -m flightsmc``: the ``flightsmc`` command (as ``python -m flightsmc.cli``)."""

import sys

from .cli import main

sys.exit(main())
