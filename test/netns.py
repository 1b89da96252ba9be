"""Two network namespaces joined by a veth pair, for the multi-host test and benchmark:
hosts ``a`` and ``b`` at 198.18.<n>.1/24 and .2/24 (198.18.0.0/15 is for benchmarks, RFC 2544),
multicast routed over the veth (DDS discovery). Needs root and ``ip netns``."""

from __future__ import annotations

import os
import secrets
import subprocess
import sys


class NetnsError(RuntimeError):
    """The namespaces could not be made: the message names the command and its error."""


def _ip(*args, netns=None):
    cmd = ["ip"] + (["netns", "exec", netns, "ip"] if netns else []) + list(args)
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=20)
    if out.returncode != 0:
        raise NetnsError(f"`{' '.join(cmd)}`: {out.stderr.strip() or out.stdout.strip()} "
                         "(needs root and ip netns)")


class TwoHosts:
    """``hosts`` (netns names), ``addrs`` (their IPv4 addresses) and ``veth`` (device names),
    by host key ``a`` / ``b``; :meth:`delete` removes both namespaces (the pair goes too)."""

    def __init__(self):
        tag = secrets.token_hex(3)
        subnet = int(tag[:2], 16)
        self.hosts = {"a": f"bsmh_a_{tag}", "b": f"bsmh_b_{tag}"}
        self.addrs = {"a": f"198.18.{subnet}.1", "b": f"198.18.{subnet}.2"}
        self.veth = {"a": f"bsva{tag}", "b": f"bsvb{tag}"}
        self._made = []
        try:
            for h in self.hosts.values():
                _ip("netns", "add", h)
                self._made.append(h)
            _ip("link", "add", self.veth["a"], "netns", self.hosts["a"], "type", "veth",
                "peer", "name", self.veth["b"], "netns", self.hosts["b"])
            for k in ("a", "b"):
                _ip("link", "set", "lo", "up", netns=self.hosts[k])
                _ip("addr", "add", f"{self.addrs[k]}/24", "dev", self.veth[k],
                    netns=self.hosts[k])
                _ip("link", "set", self.veth[k], "up", "multicast", "on", netns=self.hosts[k])
                # DDS discovery is multicast: its group goes out over the veth
                _ip("route", "add", "224.0.0.0/4", "dev", self.veth[k], netns=self.hosts[k])
        except BaseException:
            self.delete()
            raise

    def peer(self, k: str) -> str:
        return self.addrs["b" if k == "a" else "a"]

    def env(self, k: str, environ=None) -> dict:
        """The environment of a process on host ``k``: discovery opted in (SUBNET), the other
        host as a static peer, DDS over UDP (not shared memory, which crosses namespaces)."""
        env = dict(os.environ if environ is None else environ,
                   ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET", ROS_STATIC_PEERS=self.peer(k),
                   FASTDDS_BUILTIN_TRANSPORTS="UDPv4")
        env.pop("ROS_LOCALHOST_ONLY", None)
        return env

    def popen(self, k: str, args, out_path, environ=None):
        """``python ARGS`` on host ``k``, output to ``out_path``: ``(Popen, log file)``."""
        log = open(out_path, "w", encoding="utf-8")
        proc = subprocess.Popen(["ip", "netns", "exec", self.hosts[k], sys.executable, *args],
                                env=self.env(k, environ), stdout=log,
                                stderr=subprocess.STDOUT, start_new_session=True)
        return proc, log

    def rx_bytes(self, k: str) -> int:
        out = subprocess.run(["ip", "netns", "exec", self.hosts[k], "cat",
                              f"/sys/class/net/{self.veth[k]}/statistics/rx_bytes"],
                             capture_output=True, text=True, timeout=20).stdout.strip()
        return int(out or 0)

    def delete(self) -> None:
        for h in self._made:
            subprocess.run(["ip", "netns", "del", h], capture_output=True, timeout=20)
        self._made = []


class LoopbackHost:
    """One network namespace with only its loopback up: a graph started in it (``popen``)
    discovers nothing outside, so two graphs on one domain, each in its own, cannot cross.
    DDS goes over UDP there (shared memory would cross namespaces). :meth:`delete` removes
    it."""

    def __init__(self, label: str = "lo"):
        self.name = f"bslo_{label}_{secrets.token_hex(3)}"
        _ip("netns", "add", self.name)
        try:
            _ip("link", "set", "lo", "up", netns=self.name)
        except BaseException:
            self.delete()
            raise

    def popen(self, command, cwd, out_path):
        """``command`` (a list) in the namespace, output to ``out_path``: (Popen, log)."""
        log = open(out_path, "w+", encoding="utf-8")
        env = dict(os.environ, FASTDDS_BUILTIN_TRANSPORTS="UDPv4")
        proc = subprocess.Popen(["ip", "netns", "exec", self.name, *command], cwd=cwd, env=env,
                                stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        return proc, log

    def delete(self) -> None:
        subprocess.run(["ip", "netns", "del", self.name], capture_output=True, timeout=20)
