"""Running a scenario: pre-run checks, the simulation, its clearance report and plots."""
