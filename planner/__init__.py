"""Potential-field path planning on occupancy maps, with reference planners and metrics."""
