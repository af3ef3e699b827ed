"""The kiro command."""
