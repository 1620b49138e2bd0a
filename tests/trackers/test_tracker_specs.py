"""Spec strings, options and discovery of serial ports that look like trackers."""

from __future__ import annotations

import pytest
from serial.tools.list_ports_common import ListPortInfo

import puppet.devices as devices
from puppet.devices import registry, trackers
from puppet.errors import DeviceError


def port(device, vid=None, pid=None, product=None, manufacturer=None):
    info = ListPortInfo(device, skip_link_detection=True)
    info.vid, info.pid, info.product, info.manufacturer = vid, pid, product, manufacturer
    return info


def test_discovery_classifies_ports():
    polhemus = trackers.classify_port(port("/dev/ttyUSB0", 0x0F44, 0xFF20, "Polhemus Liberty", "Polhemus"))
    assert polhemus.spec == "tracker:liberty:/dev/ttyUSB0" and polhemus.model == "Polhemus Liberty"
    assert polhemus.vendor_id == 0x0F44 and polhemus.note == ""
    unknown = trackers.classify_port(port("/dev/ttyUSB1", 0x0F44, 0x0002, "USB device"))
    assert unknown.protocol == "liberty" and "guessed" in unknown.note
    ftdi = trackers.classify_port(port("/dev/ttyUSB2", 0x0403, 0x6001, "FT232R USB UART"))
    assert ftdi.spec == "tracker:fastrak:/dev/ttyUSB2" and ftdi.note.startswith("maybe")
    arduino = trackers.classify_port(port("/dev/ttyACM0", 0x2341, 0x8036, "Leonardo"))
    assert arduino.spec == "tracker:line:/dev/ttyACM0" and "maybe" in arduino.note
    assert trackers.classify_port(port("/dev/ttyS0")) is None, "plain UARTs without USB IDs are not listed"
    assert trackers.classify_port(port("/dev/ttyUSB3", 0x046D, 0xC52B)) is None


def test_discover_runs_on_this_machine():
    found = trackers.discover()
    assert all(info.kind == "tracker" and info.spec.startswith("tracker:") for info in found)
    assert "pyserial" in trackers.status()


def test_registry_routes_tracker_specs():
    kind, target, options = registry.parse_spec("tracker:fastrak:/dev/ttyUSB0?baud=38400&station=1,2&units=in")
    device = registry.driver(kind).open_spec(target, options)
    assert device.info.spec == "tracker:fastrak:/dev/ttyUSB0" and device.info.protocol == "fastrak-binary"
    assert device.transport.baud == 38400 and device.parser.stations == (1, 2) and device.parser.units == "in"
    assert device.header_extra == {"baud": 38400, "station": [1, 2], "units": "in"}
    assert device.state == "closed"


@pytest.mark.parametrize("spec,message", [
    ("tracker", "give a protocol and a port"),
    ("tracker:fastrak", "give a protocol and a port"),
    ("tracker:polaris:/dev/ttyUSB0", "unknown tracker protocol 'polaris'"),
    ("tracker:fastrak:/dev/x?range=72", "option 'range' does not apply to fastrak"),
    ("tracker:liberty:/dev/x?format=ascii", "option 'format' does not apply to liberty"),
    ("tracker:fastrak:/dev/x?station=5", "station='5': Polhemus FASTRAK has stations 1..4"),
    ("tracker:patriot:/dev/x?station=3", "Polhemus Patriot has stations 1..2"),
    ("tracker:liberty:/dev/x?station=one", "give station numbers like 1"),
    ("tracker:liberty:/dev/x?baud=fast", "baud='fast' is not a number"),
    ("tracker:fastrak:/dev/x?units=mm", "units='mm' must be cm or in"),
    ("tracker:flock:/dev/x?range=50", "range='50' must be 36, 72 or 144"),
    ("tracker:line:/dev/x?dtr=maybe", "dtr='maybe' must be 0 or 1"),
    ("tracker:line:/dev/x?timeout=-1", "timeout='-1' must be positive"),
])
def test_bad_specs_are_one_line_errors(spec, message):
    with pytest.raises(DeviceError) as err:
        devices.open(spec)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_line_protocol_clears_dtr_by_default():
    assert trackers.open_spec("line:/dev/ttyACM0", {}).transport.dtr is False
    assert trackers.open_spec("line:/dev/ttyACM0", {"dtr": "1"}).transport.dtr is True
    assert trackers.open_spec("fastrak:/dev/ttyUSB0", {}).transport.dtr is None
