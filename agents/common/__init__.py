"""agents/common package."""
