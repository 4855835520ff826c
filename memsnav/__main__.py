import sys

from memsnav.cli import main

sys.exit(main())
