"""agents/uav package."""
