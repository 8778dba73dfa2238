"""Dynamic planar elastica coupled to a quasi-static drop (see docs/sim.md)."""
