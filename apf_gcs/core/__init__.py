"""The tracking core: pure code that both the controller and the simulator use.

The law (eqs. 11-20) and the preview law, the output stages, frames, missions,
the log schema and metrics, the fence and the envelope's rules, the errors and
argument types, and the vehicle models the offline loop and apf-sim fly
(``core.models``). No sockets, no clock, no pymavlink: numbers in, numbers out.
"""
