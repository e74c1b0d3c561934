"""Which packets leave the machine while a command runs: captures everything on the outward
interface (default: the one of the default route; nothing is filtered out) with tcpdump, then
prints the packet count and the top destinations, DNS queries and HTTP request lines. A quiet
capture of equal length follows, so that the sandbox's own background traffic can be told
apart. Figures are reported, never asserted; it exits 0 whatever the command's status.

    .venv/bin/python bench/network_capture.py --sweep-test     # around test/test_sweep.py
    .venv/bin/python bench/network_capture.py --demo           # around `make demo`
    .venv/bin/python bench/network_capture.py --interface eth0 -- sleep 5

Needs tcpdump (`apt-get install -y tcpdump`) and the right to capture (root or CAP_NET_RAW).
"""

from __future__ import annotations

import argparse
import ipaddress
import os
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PRESETS = {"sweep_test": [str(ROOT / ".venv" / "bin" / "python"), "-m", "pytest",
                          "test/test_sweep.py", "-q"],
           "demo": ["make", "demo"]}
TOP = 10
HTTP_METHODS = (b"GET ", b"PUT ", b"POST ", b"HEAD ", b"DELETE ", b"PATCH ", b"OPTIONS ")
ETHERNET, LINUX_SLL, LINUX_SLL2 = 1, 113, 276
"""pcap link types: eth0 and lo give Ethernet frames, `-i any` the Linux cooked headers."""
OUTGOING = 4
"""The Linux cooked header's packet type of a packet this host sent."""


def default_interface() -> str:
    """The interface of the IPv4 default route."""
    for line in Path("/proc/net/route").read_text().splitlines()[1:]:
        fields = line.split()
        if fields[1] == "00000000" and int(fields[3], 16) & 0x2:  # destination 0, RTF_GATEWAY
            return fields[0]
    raise SystemExit("no default route: name the interface with --interface")


@dataclass
class Summary:
    packets: int = 0
    outbound: int = 0
    destinations: Counter[str] = field(default_factory=Counter)
    """'proto address:port' of outbound packets -> count."""
    sources: Counter[str] = field(default_factory=Counter)
    """'proto address:port' of the other packets (inbound, broadcast seen) -> count."""
    dns_queries: Counter[str] = field(default_factory=Counter)
    http_requests: Counter[str] = field(default_factory=Counter)


def _address(raw: bytes) -> str:
    return str(ipaddress.ip_address(raw))


def _dns_question(payload: bytes) -> str | None:
    """'name (type N)' of a DNS query's first question, or None if it is no query."""
    if len(payload) < 12 or payload[2] & 0x80 or not struct.unpack("!H", payload[4:6])[0]:
        return None
    labels, offset = [], 12
    while offset < len(payload) and payload[offset]:
        length = payload[offset]
        labels.append(payload[offset + 1:offset + 1 + length].decode(errors="replace"))
        offset += 1 + length
    kind = payload[offset + 1:offset + 3]
    return f"{'.'.join(labels)} (type {int.from_bytes(kind) if len(kind) == 2 else '?'})"


def _add_packet(summary: Summary, frame: bytes, link: int, own_mac: bytes) -> None:
    summary.packets += 1
    if link == ETHERNET:
        outbound, ethertype, offset = frame[6:12] == own_mac, frame[12:14], 14
        if ethertype == b"\x81\x00":  # one VLAN tag
            ethertype, offset = frame[16:18], 18
    elif link == LINUX_SLL:
        outbound, ethertype, offset = frame[0:2] == b"\x00\x04", frame[14:16], 16
    elif link == LINUX_SLL2:
        outbound, ethertype, offset = frame[10] == OUTGOING, frame[0:2], 20
    else:
        outbound, ethertype, offset = False, b"", 0
    packet = frame[offset:]
    proto, source, destination, sport, dport, payload = "other", "?", "?", None, None, b""
    if ethertype == b"\x08\x00" and len(packet) >= 20:
        header, number = (packet[0] & 0xF) * 4, packet[9]
        source, destination = _address(packet[12:16]), _address(packet[16:20])
        proto = {1: "icmp", 6: "tcp", 17: "udp"}.get(number, f"ip{number}")
        payload = packet[header:]
    elif ethertype == b"\x86\xdd" and len(packet) >= 40:
        number = packet[6]
        source, destination = _address(packet[8:24]), _address(packet[24:40])
        proto = {58: "icmp6", 6: "tcp", 17: "udp"}.get(number, f"ip6-{number}")
        payload = packet[40:]  # extension headers are not followed
    elif ethertype == b"\x08\x06" and len(packet) >= 28:
        proto, source, destination = "arp", _address(packet[14:18]), _address(packet[24:28])
    elif ethertype:
        proto = f"ethertype 0x{ethertype.hex()}"
    if proto in ("tcp", "udp") and len(payload) >= 8:
        sport, dport = struct.unpack("!HH", payload[:4])
        if proto == "udp":
            payload = payload[8:]
        else:
            payload = payload[(payload[12] >> 4) * 4:] if len(payload) >= 20 else b""
    if outbound:
        summary.outbound += 1
        summary.destinations[f"{proto} {destination}" + (f":{dport}" if dport else "")] += 1
    else:
        summary.sources[f"{proto} {source}" + (f":{sport}" if sport else "")] += 1
    if proto == "udp" and dport in (53, 5353) and (question := _dns_question(payload)):
        summary.dns_queries[f"{question} to {destination}"] += 1
    if proto == "tcp" and payload.startswith(HTTP_METHODS):
        request = payload.split(b"\r\n", 1)[0].decode(errors="replace")
        summary.http_requests[f"{request} to {destination}:{dport}"] += 1


def read_pcap(path: Path, own_mac: bytes) -> Summary:
    """Summarise a classic pcap file as tcpdump -w writes it (this host's byte order)."""
    data, summary = path.read_bytes(), Summary()
    if len(data) < 24:
        return summary
    endian = "<" if data[:4] in (b"\xd4\xc3\xb2\xa1", b"\x4d\x3c\xb2\xa1") else ">"
    link = struct.unpack(endian + "I", data[20:24])[0] & 0xFFFF
    offset = 24
    while offset + 16 <= len(data):
        captured = struct.unpack(endian + "I", data[offset + 8:offset + 12])[0]
        _add_packet(summary, data[offset + 16:offset + 16 + captured], link, own_mac)
        offset += 16 + captured
    return summary


class Capture:
    """tcpdump writing every packet on `interface` to a file until stopped."""

    def __init__(self, interface: str, path: Path) -> None:
        self.path = path
        # Each packet handed over and written as it comes: none left in a buffer at the stop.
        self.process = subprocess.Popen(["tcpdump", "-i", interface, "-n", "--immediate-mode",
                                         "-U", "-w", str(path)], stderr=subprocess.PIPE,
                                        text=True)
        assert self.process.stderr is not None
        said = ""
        while "listening on" not in said:  # the capture has begun (after any warnings)
            line = self.process.stderr.readline()
            if not line:  # it exited
                self.process.wait()
                raise SystemExit(f"tcpdump failed: {said}")
            said += line

    def stop(self) -> str:
        """Stop; returns tcpdump's closing report (packets captured, dropped by kernel)."""
        time.sleep(0.5)  # late replies to the last packets of the command
        self.process.send_signal(signal.SIGINT)
        _, report = self.process.communicate(timeout=30)
        return " ".join(line.strip() for line in report.splitlines() if line.strip())


def print_summary(title: str, summary: Summary, seconds: float, report: str) -> None:
    print(f"{title}: {summary.packets} packets in {seconds:.1f} s "
          f"({summary.outbound} sent by this host); tcpdump: {report}")
    for heading, counts in (("top destinations of sent packets", summary.destinations),
                            ("top sources of the other packets", summary.sources),
                            ("DNS queries", summary.dns_queries),
                            ("HTTP requests", summary.http_requests)):
        if counts:
            print(f"  {heading}:")
            for key, count in counts.most_common(TOP):
                print(f"    {count:6d}  {key}")
            if len(counts) > TOP:
                print(f"    ... and {len(counts) - TOP} more")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--interface", help="default: the interface of the default route")
    parser.add_argument("--no-baseline", action="store_true",
                        help="skip the quiet capture of equal length after the command")
    preset = parser.add_mutually_exclusive_group()
    preset.add_argument("--sweep-test", action="store_true",
                        help=f"run: {' '.join(PRESETS['sweep_test'])}")
    preset.add_argument("--demo", action="store_true", help="run: make demo")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="-- COMMAND...")
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    for name in PRESETS:
        if getattr(args, name):
            if command:
                parser.error(f"--{name.replace('_', '-')} takes no command")
            command = PRESETS[name]
    if not command:
        parser.error("give a preset or -- COMMAND...")
    if shutil.which("tcpdump") is None:
        raise SystemExit("tcpdump is not installed (not on PATH): install it with "
                         "`sudo apt-get install -y tcpdump` (Debian/Ubuntu), then run again")
    interface = args.interface or default_interface()
    mac_file = Path(f"/sys/class/net/{interface}/address")
    # Ethernet frames tell sent from received by their source address.
    own_mac = b""
    if mac_file.exists():
        own_mac = bytes.fromhex(mac_file.read_text().strip().replace(":", ""))

    # DDS stays on this machine, on a domain of its own, as `make` sets it.
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 90 + 10))
    print(f"capturing on {interface}, everything; ROS_AUTOMATIC_DISCOVERY_RANGE="
          f"{env['ROS_AUTOMATIC_DISCOVERY_RANGE']} ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}; "
          f"running: {' '.join(command)}", flush=True)
    with tempfile.TemporaryDirectory() as scratch:
        during = Capture(interface, Path(scratch) / "command.pcap")
        started = time.monotonic()
        status = subprocess.run(command, cwd=ROOT, env=env, check=False).returncode
        seconds = time.monotonic() - started
        report = during.stop()
        print(f"command exited with status {status}")
        print_summary(f"{interface} during the command", read_pcap(during.path, own_mac),
                      seconds, report)
        if not args.no_baseline:
            # After, not before: only now is the length known.
            quiet = Capture(interface, Path(scratch) / "baseline.pcap")
            time.sleep(seconds)
            report = quiet.stop()
            print_summary(f"{interface} quiet baseline, nothing run",
                          read_pcap(quiet.path, own_mac), seconds, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
