"""``python -m mva_tutorial.data``: :func:`mva_tutorial.data.cli.main`."""

import sys

from .cli import main

sys.exit(main())
