"""Example data and runnable scripts for asis."""
