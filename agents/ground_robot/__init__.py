"""agents/ground_robot package."""
