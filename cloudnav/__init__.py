"""cloudnav package."""
