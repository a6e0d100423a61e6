"""Gymnasium wrappers: the TactileReflex safety layer, the frozen-effort baseline, telemetry."""
