"""``python -m ecflow_opt.cli`` is the ``ecflow`` command."""

import sys

from .main import main

sys.exit(main())
