"""app/riskmap package."""
