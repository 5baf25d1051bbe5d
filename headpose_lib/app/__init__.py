"""The application: the `headpose` command, prediction for any recording, and motion export."""
