"""Small numeric helpers shared by every package."""
