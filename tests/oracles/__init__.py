"""Test oracles: Python references of the FMUs' C (the seeded signals, the plant, the road, the
observers, the car) that the tests compare the FMUs with; never shipped in the package."""
