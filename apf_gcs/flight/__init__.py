"""The flight: a sans-I/O machine (events in, actions out, an injected clock) made
of phases chained by a small coordinator, the setpoint stream, the target
sources, the readiness check, and the asyncio session that drives it over a
link."""
