"""Scenario files (terrain, start, goal, disturbances) and the code that reads and queries them."""
