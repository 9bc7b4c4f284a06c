"""``python -m onnverify`` runs the CLI."""

import sys

from onnverify.cli import main

sys.exit(main())
