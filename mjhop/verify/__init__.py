"""Checks of an optimum: the requirements and their verdicts, independent re-integration, cached accuracy checks."""
