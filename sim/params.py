"""apf-sim's parameter protocol: PARAM_REQUEST_LIST, PARAM_REQUEST_READ and
PARAM_SET, each answered by PARAM_VALUE with the value in force. A set that is
out of range or not finite is refused (counted, and said in a STATUSTEXT)."""

from __future__ import annotations

import math

from apf_gcs.mavlink.dialect import mavlink


class ParamServer:
    """The vehicle's parameters on the wire; ``bridge`` gives the connection, counters and STATUSTEXT."""

    def __init__(self, bridge) -> None:
        self.bridge = bridge
        self.params = bridge.vehicle.params

    def send_param(self, name: str) -> None:
        names = list(self.params)
        self.bridge.mav.param_value_send(name.encode(), float(self.params[name].value),
                                         mavlink.MAV_PARAM_TYPE_REAL32, len(names), names.index(name))

    def on_param_request_list(self, msg) -> None:
        for name in self.params:
            self.send_param(name)

    @staticmethod
    def _param_name(raw) -> str:
        return raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)

    def on_param_request_read(self, msg) -> None:
        names = list(self.params)
        if 0 <= msg.param_index < len(names):
            return self.send_param(names[msg.param_index])
        name = self._param_name(msg.param_id).rstrip("\x00")
        if name in self.params:
            return self.send_param(name)
        self.bridge.stats["unknown_param"] += 1

    def on_param_set(self, msg) -> None:
        name = self._param_name(msg.param_id).rstrip("\x00")
        param = self.params.get(name)
        if param is None:
            self.bridge.stats["unknown_param"] += 1
            return self.bridge.statustext(f"Param: unknown {name[:30]}", mavlink.MAV_SEVERITY_WARNING)
        value = msg.param_value
        if not math.isfinite(value) or not param.lo <= value <= param.hi:
            self.bridge.stats["refused_param"] += 1
            self.bridge.statustext(f"Param: {name} {value} not in {param.lo:g}..{param.hi:g}",
                                   mavlink.MAV_SEVERITY_WARNING)
        else:
            param.value = float(value)
        self.send_param(name)  # the protocol's answer either way: the value now in force
