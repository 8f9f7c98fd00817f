"""app/coordinator package."""
