"""Shared by the app tests: a place and a time where the sun is well up (Munich, a June afternoon)."""

MUNICH = "48.1374,11.5755,520"
AFTERNOON = "2024-06-21T15:30:00+02:00"
