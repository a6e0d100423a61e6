import sys

from tactilereflex_gym.cli import main

sys.exit(main())
