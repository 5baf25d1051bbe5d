"""headpose: predicting head pose in dyadic conversation, on a synthetic corpus we generate."""

__version__ = "0.1.0"
