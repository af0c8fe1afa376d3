"""Rerun logging: the one side channel every stage may write to."""
