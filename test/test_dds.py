"""The DDS settings of a local run and the reader of bound addresses, without DDS (issue 13, "Network")."""

import socket
import xml.etree.ElementTree as ET

from chute_mapper.ros import dds

NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def test_the_profile_binds_udp_to_loopback_only_and_turns_the_builtin_transports_off():
    root = ET.parse(dds.PROFILE).getroot()
    udp = [t for t in root.iterfind("f:transport_descriptors/f:transport_descriptor", NS)
           if t.findtext("f:type", namespaces=NS) == "UDPv4"]
    assert len(udp) == 1
    assert [a.text for a in udp[0].iterfind("f:interfaceWhiteList/f:address", NS)] == ["127.0.0.1"]
    (participant,) = root.iterfind("f:participant", NS)
    assert participant.get("is_default_profile") == "true"
    rtps = participant.find("f:rtps", NS)
    assert rtps.findtext("f:useBuiltinTransports", namespaces=NS) == "false"
    used = [t.text for t in rtps.iterfind("f:userTransports/f:transport_id", NS)]
    assert udp[0].findtext("f:transport_id", namespaces=NS) in used


def test_a_local_run_gets_localhost_discovery_fast_dds_and_the_profile():
    env = dds.localhost_env({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"})
    profile = str(dds.PROFILE)
    assert env == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
                   "FASTRTPS_DEFAULT_PROFILES_FILE": profile, "FASTDDS_DEFAULT_PROFILES_FILE": profile}
    assert dds.PROFILE.is_file()


def test_the_launchers_and_tests_environment_is_the_local_one(tmp_path):
    import os

    from launch_scripts.processes import ROS_KEYS, ros_env

    env = ros_env(7, tmp_path / "log", base={"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"})
    assert {k: env[k] for k in dds.ENV_KEYS} == dds.localhost_env({})
    assert set(dds.ENV_KEYS) <= set(ROS_KEYS)  # the launcher's own node adopts them too
    assert {k: os.environ[k] for k in dds.ENV_KEYS} == dds.localhost_env({})  # conftest


def test_bound_sockets_reads_this_process_addresses():
    import os

    loop = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    anyaddr = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tcp6 = socket.socket(socket.AF_INET6, socket.SOCK_STREAM)
    try:
        loop.bind(("127.0.0.1", 0))
        anyaddr.bind(("0.0.0.0", 0))
        tcp6.bind(("::1", 0))
        tcp6.listen()  # a TCP socket shows in /proc once it listens
        found = dds.bound_sockets(os.getpid())
        assert dds.Bound("udp", "127.0.0.1", loop.getsockname()[1]) in found
        assert dds.Bound("udp", "0.0.0.0", anyaddr.getsockname()[1]) in found
        assert dds.Bound("tcp6", "::1", tcp6.getsockname()[1]) in found
        assert [b.loopback for b in found if b.port == loop.getsockname()[1]] == [True]
        assert [b.loopback for b in found if b.port == anyaddr.getsockname()[1]] == [False]
    finally:
        for s in (loop, anyaddr, tcp6):
            s.close()


def test_a_socket_off_loopback_counts_as_listening_on_a_domain_port_or_a_port_it_chose():
    d = 5
    rtps = dds.domain_ports(d)
    assert (rtps.start, rtps.stop) == (7400 + 250 * 5, 7400 + 250 * 6)
    eph = dds.ephemeral_ports().start
    sockets = [dds.Bound("udp", "0.0.0.0", rtps.start + 10), dds.Bound("udp", "127.0.0.1", rtps.start + 11),
               dds.Bound("udp", "192.0.2.2", eph + 7), dds.Bound("udp", "0.0.0.0", 7000),
               dds.Bound("udp", "127.0.0.1", 7001)]
    assert dds.listening_off_loopback(sockets, d) == [sockets[0], sockets[3]]
