"""Telling look-alike library types apart and saying how sure the detection is (issue 12)."""
