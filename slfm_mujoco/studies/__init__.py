"""Studies of many runs: Monte Carlo, the study store and steps, tuning, the named studies."""
