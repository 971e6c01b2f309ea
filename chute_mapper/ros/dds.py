"""DDS settings for runs on one machine, and a reader of the addresses a process has bound, ROS-free.

``localhost_env`` is what every process the project starts locally gets (the launcher, replay, the bench, the
tests): discovery on localhost (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), Fast DDS as the RMW (the only one
on PyPI), and the project's Fast DDS profile (``PROFILE``): UDP on 127.0.0.1 only, plus shared memory.

What is measured (Fast DDS 2.14.5, rmw_fastrtps_cpp 8.4.3; ``test/test_ros_faults.py``): without the profile a
participant binds its discovery and data ports on 0.0.0.0, and a send socket on the machine's own address; with it
every port it listens on is bound to 127.0.0.1. Under ``LOCALHOST`` the RMW adds a UDP transport of its own with
no interface list, whose two send sockets (ephemeral ports) bind 0.0.0.0 and the outside address; they send only
to discovered locators, which are all on loopback. ``bound_sockets`` reads what a process has bound, from
``/proc`` (Linux).
"""

from __future__ import annotations

import os
import socket
import struct
from dataclasses import dataclass
from pathlib import Path

PROFILE = Path(__file__).resolve().parents[1] / "config" / "fastdds_localhost.xml"
RMW = "rmw_fastrtps_cpp"
PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")  # Fast DDS 2.x reads the first
ENV_KEYS = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION", *PROFILE_VARS)

# RTPS well-known ports (DDSI-RTPS 9.6.1.1, Fast DDS defaults): a domain's ports are PB + DG * domain + offsets
PORT_BASE, DOMAIN_GAIN, PARTICIPANT_GAIN = 7400, 250, 2
LOOPBACK = ("127.0.0.1", "::1")


def localhost_env(env: dict[str, str], profile: Path = PROFILE) -> dict[str, str]:
    """Set, in ``env``, the DDS settings of a run on one machine; returns ``env``."""
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["RMW_IMPLEMENTATION"] = RMW  # the profile is Fast DDS's: another RMW would not read it
    for var in PROFILE_VARS:
        env[var] = str(profile)
    return env


def domain_ports(domain: int) -> range:
    """The UDP ports RTPS gives a domain: discovery and user traffic, unicast and multicast, every participant."""
    start = PORT_BASE + DOMAIN_GAIN * domain
    return range(start, start + DOMAIN_GAIN)


@dataclass(frozen=True)
class Bound:
    proto: str  # udp, udp6, tcp, tcp6
    address: str
    port: int

    @property
    def loopback(self) -> bool:
        return self.address in LOOPBACK or self.address.startswith("127.")

    def __str__(self) -> str:
        return f"{self.proto} {self.address}:{self.port}"


def _address(hex_addr: str) -> str:
    raw = bytes.fromhex(hex_addr)
    if len(raw) == 4:
        return socket.inet_ntop(socket.AF_INET, struct.pack("<I", int(hex_addr, 16)))
    words = struct.unpack("<4I", raw)  # /proc writes IPv6 as four host-order 32-bit words
    return socket.inet_ntop(socket.AF_INET6, struct.pack(">4I", *words))


def socket_inodes(pid: int) -> set[int]:
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:  # closed meanwhile
            continue
        if target.startswith("socket:["):
            inodes.add(int(target[len("socket:["):-1]))
    return inodes


def bound_sockets(pid: int, protos: tuple[str, ...] = ("udp", "udp6", "tcp", "tcp6")) -> list[Bound]:
    """The IP sockets process ``pid`` holds, with the local address and port each is bound to."""
    inodes = socket_inodes(pid)
    found = []
    for proto in protos:
        try:
            lines = Path(f"/proc/{pid}/net/{proto}").read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if int(fields[9]) in inodes:
                addr, port = fields[1].split(":")
                found.append(Bound(proto, _address(addr), int(port, 16)))
    return found


def ephemeral_ports() -> range:
    """The kernel's range for ports it picks itself (a socket bound to port 0: what Fast DDS's send sockets get)."""
    try:
        low, high = map(int, Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split())
    except (OSError, ValueError):
        low, high = 32768, 60999
    return range(low, high + 1)


def listening_off_loopback(sockets: list[Bound], domain: int) -> list[Bound]:
    """The sockets a DDS participant could be reached on from outside the machine: bound to an address other than
    loopback on one of the domain's RTPS ports or on a port the kernel did not pick (a send socket's is an
    ephemeral port outside the domain's range)."""
    rtps, ephemeral = domain_ports(domain), ephemeral_ports()
    return [s for s in sockets if not s.loopback and (s.port in rtps or s.port not in ephemeral)]
