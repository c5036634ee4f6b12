"""``zswarm run --auth``: per-process credentials and the router's access-control rules.

The launcher makes a user and a random password for the world, each agent and its
liveliness watcher (``logs/../auth/users.txt``, mode 0600), and starts the router with
Zenoh's user/password authentication and an access-control list whose default is *deny*:

* agent i may put only on its own keys (its reference, its radio packets), declare only
  its own liveliness token, subscribe only to its own inputs (and, with direct radio,
  the others' packets), and ask for the scenario;
* the world may put only sensor frames, radio deliveries and UVDAR tracks, subscribe to
  references and radio packets, declare the world's token and serve the scenario;
* the watcher may only follow liveliness tokens.

What it protects: a process without credentials cannot open a session with the router at
all; a process with one agent's credentials cannot fly another UAV, feed another agent, or
pose as the world. What it does not: the credentials travel in the processes'
environment (``ZSWARM_USER``/``ZSWARM_PASSWORD``, readable by the same OS user and root)
and, on plain ``tcp/`` endpoints, the traffic is neither encrypted nor signed: use TLS
endpoints across untrusted networks; a compromised agent can still lie about its own
state. TLS (``--tls``, :func:`make_tls`) is the other half: it encrypts and proves the
router to the clients, but authenticates no client, so alone it lets anyone in.
"""

from __future__ import annotations

import json
import os
import secrets
from pathlib import Path

from zswarm.wire.access import access_control


def make(folder: Path, run: str, n: int) -> dict[str, dict[str, str]]:
    """Write ``users.txt`` and ``router.json`` (both 0600) in ``folder``; returns each
    process's environment additions by name (``world``, ``watch``, ``agent-<i>``)."""
    _private_dir(folder)
    users = {name: secrets.token_urlsafe(18) for name in ("world", "watch", *(f"agent-{i}" for i in range(n)))}
    users_file = folder / "users.txt"
    router_file = folder / "router.json"
    for path, text in (
        (users_file, "".join(f"{u}:{p}\n" for u, p in users.items())),
        (
            router_file,
            json.dumps(
                {
                    "transport": {"auth": {"usrpwd": {"dictionary_file": str(users_file.resolve())}}},
                    "access_control": access_control(run, n),
                },
                indent=1,
            ),
        ),
    ):
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(text)
    return {u: {"ZSWARM_USER": u, "ZSWARM_PASSWORD": p} for u, p in users.items()}


def _private_dir(folder: Path) -> None:
    """``folder``, made if need be, readable by its owner only (0700): what is made in it is
    never readable by another user, not even between its creation and a chmod."""
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    os.chmod(folder, 0o700)  # one made before, or under a umask that took bits away


def make_tls(folder: Path, host: str = "localhost") -> dict[str, str]:
    """A throw-away CA and a router certificate for ``host`` (and 127.0.0.1), made with
    ``openssl`` in ``folder`` (0700); returns the environment that points the router at its
    certificate and every client at the CA.

    Left in ``folder``: ``ca.pem`` (the CA's certificate: public, what clients verify the
    router with), ``router.pem`` and ``router.key`` (0600: whoever reads it can pose as the
    router). The CA's key is deleted once it has signed the router's certificate: nothing
    needs it after, and with it anyone could sign a router certificate every process
    trusts. What this does not do: authenticate clients (the router asks for no client
    certificate; ``--auth`` does that, docs/usage.md)."""
    import subprocess

    _private_dir(folder)
    ca, ca_key = folder / "ca.pem", folder / "ca.key"
    cert, key, csr, ext = folder / "router.pem", folder / "router.key", folder / "router.csr", folder / "ext.cnf"
    ext.write_text(f"subjectAltName=DNS:{host},IP:127.0.0.1\n")
    run = lambda *a: subprocess.run(["openssl", *map(str, a)], check=True, capture_output=True)  # noqa: E731
    run(
        "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", ca_key, "-out", ca, "-days", "7", "-subj", "/CN=zswarm run CA"
    )
    run("req", "-newkey", "rsa:2048", "-nodes", "-keyout", key, "-out", csr, "-subj", f"/CN={host}")
    run("x509", "-req", "-in", csr, "-CA", ca, "-CAkey", ca_key, "-CAcreateserial", "-out", cert, "-days", "7", "-extfile", ext)
    os.chmod(key, 0o600)
    for p in (ca_key, csr, ext, folder / "ca.srl"):
        p.unlink(missing_ok=True)
    return {"ZSWARM_TLS_CA": str(ca.resolve()), "ZSWARM_TLS_CERT": str(cert.resolve()), "ZSWARM_TLS_KEY": str(key.resolve())}
