"""Helpers for the test suite and the benchmarks: real autopilots (ArduCopter
SITL, PX4 SITL) as test peers, and apf-gcs / apf-sim as processes."""
