"""The MAVLink layer: the only code that imports pymavlink (``dialect``), the link
with its one reader and many subscribers, datagram peers and signing, ground
stations, the decoded telemetry events and the autopilot profiles. apf-sim's
bridge speaks through the same pieces."""
