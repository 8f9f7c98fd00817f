"""Dynamic trajectory planning among people (thesis Ch. 7) and the Courier global planner (§9.2.2)."""
