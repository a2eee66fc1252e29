"""recorders package."""
