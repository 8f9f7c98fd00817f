"""app/api package."""
