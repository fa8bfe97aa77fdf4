"""Opening the Zenoh session of a quadlink process from [zenoh] (DESIGN.md: peer mode with
explicit endpoints and multicast scouting off locally; clients of a router under compose), and
who may do what on the listening side (Zenoh's own access_control and user/password login).

Roles: a monitor reads and writes quadlink/** but never quadlink/*/cmd/**; an operator also
commands. With a users_file, a session logs in (transport/auth/usrpwd) and its user name is its
role; without one nobody is an operator, so cmd/* is refused unless [zenoh] commands = "open".
Zenoh refuses silently: a refused put reaches nobody, a refused get has no reply.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import zenoh

from quadlink.bridge.params import ZenohConfig
from quadlink.common.schema import ConfigError

PREFIX = "quadlink"


def key_prefix(vehicle: str) -> str:
    """quadlink/<vehicle>: every key expression of one vehicle starts here."""
    return f"{PREFIX}/{vehicle}"


# Every kind of message Zenoh's ACL knows (zenoh-config's AclMessage).
MESSAGES = ("put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
            "liveliness_token", "liveliness_query", "declare_liveliness_subscriber")  # fmt: skip
ANY_LINK = ("tcp", "tls", "udp", "quic", "unixsock-stream", "ws")  # a subject matching anyone


def access_control(z: ZenohConfig) -> dict[str, Any] | None:
    """Zenoh's access_control for the listening side (module docstring); None: all open."""
    if z.commands == "open" and not z.users_file:
        return None
    rules = [{"id": "all", "messages": list(MESSAGES), "permission": "allow",
              "key_exprs": [f"{PREFIX}/**"]},
             {"id": "no_cmd", "messages": list(MESSAGES), "permission": "deny",
              "key_exprs": [f"{PREFIX}/*/cmd/**"]}]  # fmt: skip
    if not z.users_file:
        subjects = [{"id": "anyone", "link_protocols": list(ANY_LINK)}]
        policies = [{"rules": ["all", "no_cmd"], "subjects": ["anyone"]}]
    else:
        readers = [u for u in z.monitors if u not in z.operators]
        subjects = [{"id": "operators", "usernames": list(z.operators)}]
        policies = [{"rules": ["all"], "subjects": ["operators"]}]
        if readers:
            subjects.append({"id": "monitors", "usernames": readers})
            policies.append({"rules": ["all", "no_cmd"], "subjects": ["monitors"]})
        if z.commands == "open":
            subjects.append({"id": "anyone", "link_protocols": list(ANY_LINK)})
            policies.append({"rules": ["all"], "subjects": ["anyone"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}  # fmt: skip


def router_config(z: ZenohConfig) -> dict[str, Any]:
    """zenohd's configuration under docker compose (docker/zenohd.json5): listening on 7447
    with the access rules of z (the router admits the clients there)."""
    out: dict[str, Any] = {"mode": "router", "listen": {"endpoints": ["tcp/[::]:7447"]}}
    acl = access_control(z)
    if acl is not None:
        out["access_control"] = acl
    return out


# Zenoh refuses without a word to the application (the gateway never sees a refused put or
# get). Its access control's trace is the only account: "<session id> on <link> is unauthorized
# to Put (ingress) on quadlink/vehicle0/cmd", once per session and key expression.
REFUSALS_LOG = "error,zenoh::net::routing::interceptor::access_control=trace"


def log_refusals(z: ZenohConfig) -> bool:
    """With access rules, Zenoh's account of what it refuses into this process's log (stderr:
    zenoh writes its log to stdout, which is joined to stderr for it). RUST_LOG, when set, is
    used instead. Whether it is on."""
    if access_control(z) is None:
        return False
    os.dup2(2, 1)
    zenoh.init_log_from_env_or(REFUSALS_LOG)
    return True


def access_summary(z: ZenohConfig) -> str:
    """One line for the log: who may command."""
    if access_control(z) is None:
        return 'cmd/* open to anyone who reaches the port ([zenoh] commands = "open")'
    if not z.users_file:
        return ('cmd/* refused: no operator (set [zenoh] users_file and operators, or '
                'commands = "open")')  # fmt: skip
    return f"login required ({z.users_file}); cmd/* for {', '.join(z.operators)}"


def session_config(z: ZenohConfig, listens: bool) -> zenoh.Config:
    """The session's config: the bridge (listens) opens [zenoh] listen with the access rules;
    a monitor connects to [zenoh] connect, or to the bridge's listen endpoints when connect is
    empty; a session with [zenoh] user logs in."""
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(z.mode))
    c.insert_json5("scouting/multicast/enabled", "false")
    connect = list(z.connect) if (listens or z.connect) else list(z.listen)
    listen = list(z.listen) if listens else []
    c.insert_json5("connect/endpoints", json.dumps(connect))
    c.insert_json5("listen/endpoints", json.dumps(listen))
    if listens and listen:
        acl = access_control(z)
        if acl is not None:
            c.insert_json5("access_control", json.dumps(acl))
        if z.users_file:
            c.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(z.users_file))
    if z.user:
        c.insert_json5("transport/auth/usrpwd/user", json.dumps(z.user))
        c.insert_json5("transport/auth/usrpwd/password", json.dumps(_password(z)))
    tls = {"listen_certificate": z.tls_certificate, "listen_private_key": z.tls_private_key,
           "root_ca_certificate": z.tls_root_ca}  # fmt: skip
    for key, path in tls.items():
        if path:
            c.insert_json5(f"transport/link/tls/{key}", json.dumps(path))
    return c


def _password(z: ZenohConfig) -> str:
    if not z.password_file:
        raise ConfigError("[zenoh] user needs password_file")
    try:
        return Path(z.password_file).read_text().strip()
    except OSError as e:
        raise ConfigError(f"[zenoh] password_file: {e}") from None


def open_session(z: ZenohConfig, listens: bool) -> zenoh.Session:
    """A Zenoh session as [zenoh] says (see session_config)."""
    return zenoh.open(session_config(z, listens))
