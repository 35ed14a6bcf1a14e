"""python -m flexwarp: the command line."""
import sys

from flexwarp.cli import main

sys.exit(main())
