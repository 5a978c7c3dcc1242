import pytest

from dotpaint import bus
from dotpaint.px4 import LinkPorts


def test_instance_zero_is_px4_sitl():
    p = LinkPorts.for_instance(0)
    assert (p.gcs_local, p.gcs_remote, p.api_local, p.api_remote) == (18570, 14550, 14580, 14540)


def test_no_two_instances_share_a_port():
    seen = {}
    for i in range(400):
        p = LinkPorts.for_instance(i)
        for port in (p.gcs_local, p.gcs_remote, p.api_local, p.api_remote, *bus.zenoh_ports(i)):
            assert port not in seen, f"instance {i} and {seen[port]} share port {port}"
            seen[port] = i
    with pytest.raises(ValueError):
        LinkPorts.for_instance(-1)
