"""Applications: the real calibration (``tactilereflex calibrate --real``), the dry run
(``tactilereflex real --dry-run``) and the live viewer (``tactilereflex view``). They sit above the
experiments layer (the real calibration reuses Phase 1's recorder and calibration writer, the viewer
the runners' strip plot and panes) and below the command line."""
