"""The MAVLink parameter protocol (PX4's names and wire encoding): list, read, set, broadcast."""
from __future__ import annotations

from typing import Callable

from pymavlink.dialects.v20 import common as mavlink

from autopilot.link import UdpLink
from autopilot.params import BY_NAME, GAIN_PARAMS, SPECS, ParamStore, from_wire, wire_value


class ParamService:
    def __init__(self, params: ParamStore, send_all: Callable[[Callable[[mavlink.MAVLink], mavlink.MAVLink_message]], None],
                 on_gains: Callable[[], None]):
        """``send_all`` broadcasts on every link (PX4 announces a new value everywhere); ``on_gains``
        is called after a controller gain changed."""
        self.params = params
        self.send_all = send_all
        self.on_gains = on_gains

    def handle(self, link: UdpLink, msg: mavlink.MAVLink_message) -> None:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for spec in SPECS:
                link.queue(self.value_message(link.mav, spec.name))
            link.flush()
            return
        name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else msg.param_id
        if kind == "PARAM_REQUEST_READ":
            if msg.param_index >= 0:
                name = SPECS[msg.param_index].name if msg.param_index < len(SPECS) else None
            if name in BY_NAME:
                link.send(self.value_message(link.mav, name))
        elif kind == "PARAM_SET" and name in BY_NAME:
            if self.params.set(name, from_wire(BY_NAME[name], msg.param_value)) and name in GAIN_PARAMS:
                self.on_gains()
            self.send_all(lambda mav: self.value_message(mav, name))

    def value_message(self, mav: mavlink.MAVLink, name: str) -> mavlink.MAVLink_message:
        spec = BY_NAME[name]
        return mav.param_value_encode(name.encode(), wire_value(spec, self.params[name]), spec.type, len(SPECS),
                                      self.params.index(name))
