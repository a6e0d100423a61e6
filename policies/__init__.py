"""High-level policies: trajectory replay, scripted pour, teleoperation, SB3 models."""
