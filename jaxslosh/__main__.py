"""``python -m jaxslosh ...`` is the ``jaxslosh`` command."""

import sys

from jaxslosh.cli import main

sys.exit(main())
