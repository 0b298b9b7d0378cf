"""The bundled AR Drone 2.0 vehicle: its identified model (``sim.model``)."""
