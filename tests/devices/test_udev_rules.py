"""udev/70-puppet.rules: what it grants, and `udevadm verify` (systemd >= 254) via tools/verify-udev.sh."""

from __future__ import annotations

import os
import re
import shutil
import subprocess

import pytest
from devhelpers import REPO

from puppet.devices.spacemouse import MODELS

RULES = REPO / "udev" / "70-puppet.rules"


def rules():
    return [line for line in RULES.read_text().splitlines() if line.strip() and not line.startswith("#")]


def test_uaccess_only_never_world_writable():
    text = "\n".join(rules())
    assert 'TAG+="uaccess"' in text
    assert "MODE" not in text and "0666" not in text and "GROUP" not in text
    # uaccess works only before 73-seat-late.rules
    assert RULES.name < "73-seat-late.rules"


def test_every_known_spacemouse_is_granted_and_nothing_else_of_logitech():
    granted: dict[str, set[str]] = {}
    for line in rules():
        if 'SUBSYSTEM=="hidraw"' not in line:
            continue
        vendor = re.search(r'ATTRS\{idVendor\}=="([0-9a-f]{4})"', line).group(1)
        products = re.search(r'ATTRS\{idProduct\}=="([0-9a-f|]+)"', line)
        assert products, "every hidraw rule names its products (vendor 046d is all of Logitech)"
        granted.setdefault(vendor, set()).update(products.group(1).split("|"))
    for vid, pid in MODELS:
        assert f"{pid:04x}" in granted[f"{vid:04x}"], f"{vid:04x}:{pid:04x} not in the rules"
    assert "c650" not in granted["256f"]  # a CadMouse


def test_oak_cameras_and_serial_ports():
    text = "\n".join(rules())
    assert re.search(r'SUBSYSTEM=="usb", ATTRS\{idVendor\}=="03e7".*TAG\+="uaccess"', text)
    assert re.search(r'SUBSYSTEM=="tty", KERNEL=="ttyACM\[0-9\]\*\|ttyUSB\[0-9\]\*".*TAG\+="uaccess"', text)


def test_udevadm_verify():
    script = REPO / "tools" / "verify-udev.sh"
    if not shutil.which("apt-get") and not os.environ.get("UDEVADM"):
        if os.environ.get("CI"):
            pytest.fail("CI needs apt-get (or UDEVADM) to validate the udev rules")
        pytest.skip("no apt-get to fetch a udevadm >= 254, and UDEVADM is not set")
    proc = subprocess.run(["bash", str(script), str(RULES)], capture_output=True, text=True, timeout=600)
    if proc.returncode == 2 and not os.environ.get("CI"):
        pytest.skip(f"could not get a udevadm >= 254 here: {proc.stderr.strip().splitlines()[-1]}")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Fail:    0" in proc.stdout or "ok:" in proc.stderr


def test_udevadm_verify_catches_a_broken_rule(tmp_path):
    cache = os.environ.get("PUPPET_UDEV_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "puppet", "udev-backports")
    if not os.path.isdir(cache) and not os.environ.get("UDEVADM"):
        pytest.skip("needs the udevadm that test_udevadm_verify fetched")
    bad = tmp_path / "70-bad.rules"
    bad.write_text('SUBSYSTEM=="hidraw", ATTRS{idVendor}="256f", TAG+="uaccess"\n')
    proc = subprocess.run(["bash", str(REPO / "tools" / "verify-udev.sh"), str(bad)], capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 1
    assert "Invalid operator" in proc.stderr
