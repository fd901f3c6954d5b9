"""The harness: one run of a motion in the simulated world, batches of runs, the command line and plots."""
