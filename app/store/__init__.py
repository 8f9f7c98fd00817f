"""app/store package."""
