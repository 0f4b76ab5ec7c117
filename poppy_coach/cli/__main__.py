import sys

from poppy_coach.cli import main

sys.exit(main())
