"""apf-sim, the bundled AR Drone 2.0 vehicle (installed as ``apf_sim`` from the
``sim/`` folder): its identified model (``apf_sim.model``), an onboard
autopilot, a vehicle state machine that behaves as ArduPilot or PX4, and the
MAVLink bridge. It depends only on apf_gcs's tracking core (frames, mission,
argument types, errors)."""
