"""app/navigation package."""
