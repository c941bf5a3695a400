"""``python -m codegen generate ...`` (same as ``uvms generate``)."""

import sys

from .cli import main

sys.exit(main())
