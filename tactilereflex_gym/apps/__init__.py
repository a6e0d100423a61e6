"""Real-robot applications: the real calibration (``tactilereflex calibrate --real``) and the dry run
(``tactilereflex real --dry-run``). They sit above the experiments layer (the real calibration reuses
Phase 1's recorder and calibration writer) and below the command line."""
