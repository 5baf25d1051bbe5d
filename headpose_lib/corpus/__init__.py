"""The corpus as it sits on disk, the same for real and synthetic data: load, import, check, prepare, split."""
