"""Applications on top of the core and the Drake layer: demos and simulations."""
