"""`python -m otmfrac ...` is the same as the `otmfrac` command."""
import sys

from .cli import main

sys.exit(main())
