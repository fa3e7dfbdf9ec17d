"""Two hosts on one machine: two Linux network namespaces joined by a veth pair (no ROS here).

``TwoHosts`` makes namespaces ``<prefix>a`` and ``<prefix>b`` with loopback up and one end of
a veth pair each (``10.213.0.1/24`` and ``10.213.0.2/24`` by default, plus a multicast route
on the veth so DDS discovery has a way out), and deletes them (and with them the veth pair)
on :meth:`TwoHosts.close`. The namespaces have no other interface and no default route: a
process inside reaches the other namespace and nothing else, so DDS traffic with
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` stays on the link. Used by
``test/integration/test_two_hosts.py`` and ``benchmarks/cross_host.py``; see
docs/distributed.md.

Needs root (CAP_NET_ADMIN and CAP_SYS_ADMIN) and iproute2's ``ip``: :func:`unavailable` says
why not, else None.
"""

import os
import re
import shutil
import subprocess

#: The project's own link: these addresses exist only inside its namespaces.
SUBNET_PREFIX = '10.213.0'
PREFIX_LEN = 24
#: Fast DDS shares memory (/dev/shm, not namespaced) with participants it takes for the same
#: host; UDPv4 only makes every sample cross the link as on two machines.
UDP_ONLY = {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}


def _ip(*args, check=True, timeout=10.0):
    """Run ``ip ARGS``; return the CompletedProcess (raise with its stderr when ``check``)."""
    proc = subprocess.run(['ip', *args], capture_output=True, text=True, timeout=timeout)
    if check and proc.returncode != 0:
        raise RuntimeError(f'ip {" ".join(args)} failed ({proc.returncode}): '
                           f'{proc.stderr.strip()}')
    return proc


def unavailable():
    """Why namespaces cannot be made here (a sentence), or None when they can.

    Tries what :class:`TwoHosts` needs: ``ip`` on the PATH, root, and an ``ip netns add``
    (deleted again at once) of a namespace named after this process.
    """
    if shutil.which('ip') is None:
        return 'iproute2 `ip` is not installed'
    if hasattr(os, 'geteuid') and os.geteuid() != 0:
        return 'not root: network namespaces need CAP_NET_ADMIN'
    name = f'rcpyprobe{os.getpid()}'
    try:
        proc = _ip('netns', 'add', name, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f'`ip netns add` failed: {exc}'
    if proc.returncode != 0:
        return f'`ip netns add` failed: {proc.stderr.strip() or proc.returncode}'
    _ip('netns', 'delete', name, check=False)
    return None


class TwoHosts:
    """Namespaces ``a`` and ``b`` joined by a veth pair; a context manager.

    Parameters
    ----------
    tag : str or int, optional
        Makes the names unique (default: this process's PID): namespaces ``rcpy<tag>a`` /
        ``rcpy<tag>b``, veth ends ``rcv<tag>a`` / ``rcv<tag>b`` (at most 15 characters).
    subnet_prefix : str
        First three octets of the link's /24 (default ``10.213.0``): ``a`` is ``.1``, ``b``
        is ``.2``.

    Attributes
    ----------
    a, b : str
        The namespaces' names.
    veth : dict
        ``{namespace: its veth end}``.
    address : dict
        ``{namespace: its address on the link}`` (no prefix length).
    """

    def __init__(self, tag=None, subnet_prefix=SUBNET_PREFIX):
        tag = str(os.getpid() if tag is None else tag)
        self.a, self.b = f'rcpy{tag}a', f'rcpy{tag}b'
        self.veth = {self.a: f'rcv{tag}a', self.b: f'rcv{tag}b'}
        if any(len(v) > 15 for v in self.veth.values()):
            raise ValueError(f'tag {tag!r} is too long for an interface name')
        self.address = {self.a: f'{subnet_prefix}.1', self.b: f'{subnet_prefix}.2'}
        self._made = []

    def open(self):
        """Make both namespaces and the link (undone by :meth:`close` on failure)."""
        try:
            for ns in (self.a, self.b):
                _ip('netns', 'add', ns)
                self._made.append(ns)
                _ip('-n', ns, 'link', 'set', 'lo', 'up')
            # Both ends are created inside the namespaces: never an interface on the host.
            _ip('-n', self.a, 'link', 'add', self.veth[self.a], 'type', 'veth',
                'peer', 'name', self.veth[self.b], 'netns', self.b)
            for ns in (self.a, self.b):
                dev = self.veth[ns]
                _ip('-n', ns, 'addr', 'add', f'{self.address[ns]}/{PREFIX_LEN}', 'dev', dev)
                _ip('-n', ns, 'link', 'set', dev, 'up')
                # DDS discovery multicasts to 239.255.0.1: route it onto the link.
                _ip('-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', dev)
        except BaseException:
            self.close()
            raise
        return self

    def close(self):
        """Delete the namespaces (that deletes the veth pair too); idempotent."""
        errors = []
        for ns in reversed(self._made):
            proc = _ip('netns', 'delete', ns, check=False)
            if proc.returncode != 0 and ns in self.existing():
                errors.append(f'{ns}: {proc.stderr.strip()}')
        self._made = []
        if errors:
            raise RuntimeError('could not delete namespace(s): ' + '; '.join(errors))

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()

    @classmethod
    def remove_stale(cls):
        """Delete namespaces this module made for processes that no longer exist (a run
        killed before its clean-up); return their names."""
        gone = []
        for ns in sorted(cls.existing()):
            m = re.fullmatch(r'rcpy(\d+)[ab]', ns)
            if m and not os.path.exists(f'/proc/{m.group(1)}'):
                if _ip('netns', 'delete', ns, check=False).returncode == 0:
                    gone.append(ns)
        return gone

    @staticmethod
    def existing():
        """Names of the network namespaces that exist now."""
        out = _ip('netns', 'list', check=False).stdout
        return {line.split()[0] for line in out.splitlines() if line.strip()}

    def command(self, ns, cmd):
        """``cmd`` (a list) run inside namespace ``ns`` (``ip netns exec`` execs it: the PID
        of the started process is the command's own)."""
        return ['ip', 'netns', 'exec', ns, *cmd]

    def run(self, ns, cmd, **kwargs):
        """Run ``cmd`` inside ``ns`` to completion (``subprocess.run`` keyword arguments)."""
        kwargs.setdefault('capture_output', True)
        kwargs.setdefault('text', True)
        return subprocess.run(self.command(ns, cmd), **kwargs)

    def counters(self, ns):
        """``{'rx_packets', 'tx_packets', 'rx_bytes', 'tx_bytes'}`` of ``ns``'s veth end."""
        dev = self.veth[ns]
        out = {}
        for key in ('rx_packets', 'tx_packets', 'rx_bytes', 'tx_bytes'):
            proc = self.run(ns, ['cat', f'/sys/class/net/{dev}/statistics/{key}'], check=True)
            out[key] = int(proc.stdout)
        return out


def ros_env(base, domain_id, extra=None):
    """The environment of a ROS process in a namespace: ``base`` (a dict) with the domain,
    SUBNET discovery and UDPv4-only Fast DDS transports (:data:`UDP_ONLY`).

    Parameters
    ----------
    base : dict
        Environment to start from (copied).
    domain_id : int or str
        ``ROS_DOMAIN_ID``.
    extra : dict, optional
        More variables, applied last.

    Returns
    -------
    dict
    """
    env = dict(base)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    env.pop('ROS_STATIC_PEERS', None)
    env.update(UDP_ONLY)
    env.update(extra or {})
    return env
