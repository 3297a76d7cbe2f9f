"""Zenoh ``access_control`` for secure mode, generated from the vehicle list.

    write_acl(["A", "B", "C"], "out/acl.json5")   # then: v2v router --secure --acl out/acl.json5

Zenoh 1.x has no ``${cn}`` templating, so every vehicle gets its own rules. Subjects are
matched by the *TLS certificate common name* of the link (``cert_common_names``), so the
router must run with mutual TLS (``enable_mtls``) and certificates from :mod:`deploy.certs`.
Default deny; only ``allow`` rules, so the decision is simply "some rule allows it".

Vehicle X (CN ``X``):
  * ingress put / declare_queryable / reply / liveliness_token: only ``v2v/v1/veh/X/**``
    and ``v2v/v1/alive/X`` (it can only publish and answer under its own keys);
  * ingress declare_subscriber / query / liveliness subscriber+query: ``v2v/v1/**``,
    ``sim/v1/veh/X/**``, ``sim/v1/map``, ``sim/v1/clock`` (it reads all V2V traffic but
    only its own sensor feed);
  * egress put / reply / liveliness_token on the same read keys (so it receives them), and
    declare_subscriber there (so its declared publishers learn who listens), and
    egress query on its own keys (so neighbours' queries reach its queryable).
Harness (CN ``harness``): ingress put / declare_queryable / reply / liveliness_token on
``sim/v1/**`` (the only publisher of the simulated world), reads ``v2v/v1/**`` and
``sim/v1/**`` (commands, FDII reports, scans for scoring).
Routers (CN ``router`` by default, for router-to-router links): everything on
``v2v/v1/**`` and ``sim/v1/**`` in both directions.

Key-expression matching in zenoh ACL is by inclusion: a declaration of ``**`` or
``v2v/**`` is not included in ``v2v/v1/**`` and is refused; ``v2v/v1/veh/*/scan`` is.

Not defended: what a party does inside its allowed keys (a vehicle may publish nonsense
under its own keys: FDII and the signature/freshness checks deal with content); a
compromised router (it enforces the ACL: message signatures in :mod:`proto.auth` are
the defence); delete messages are not allowed for anyone.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterable

from proto.keys import SIM_CLOCK_KEY, SIM_MAP_KEY, SIM_WILDCARD, V2V_WILDCARD, alive_key, \
    check_vehicle_id

WRITE_MSGS = ["put", "declare_queryable", "reply", "liveliness_token"]
READ_MSGS = ["declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query"]
#: egress declare_subscriber: a declared publisher only sends where it knows a subscriber
#: (write-side filtering), so subscriber declarations must reach it; they carry no data.
RECV_MSGS = ["put", "reply", "liveliness_token", "declare_subscriber"]
ALL_MSGS = ["put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
            "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]


def _own_keys(v: str) -> list[str]:
    return [f"v2v/v1/veh/{v}/**", alive_key(v)]


def _read_keys(v: str) -> list[str]:
    return [V2V_WILDCARD, f"sim/v1/veh/{v}/**", SIM_MAP_KEY, SIM_CLOCK_KEY]


def _rule(rid: str, flow: str, messages: list[str], keys: list[str]) -> dict[str, Any]:
    return {"id": rid, "permission": "allow", "flows": [flow], "messages": list(messages),
            "key_exprs": list(keys)}


def acl_config(vehicle_ids: Iterable[str], harness: str = "harness",
               routers: Iterable[str] = ("router",)) -> dict[str, Any]:
    """The ``access_control`` section (a dict) for these vehicles, harness and routers."""
    vids = [check_vehicle_id(v) for v in vehicle_ids]
    if len(set(vids)) != len(vids):
        raise ValueError(f"duplicate vehicle ids in {vids}")
    routers = [check_vehicle_id(r) for r in routers]
    names = [*vids, check_vehicle_id(harness), *routers]
    if len(set(names)) != len(names):
        raise ValueError(f"vehicle ids must differ from the harness/router names: {names}")
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []

    def party(name: str, prules: list[dict[str, Any]]) -> None:
        rules.extend(prules)
        subjects.append({"id": f"cn:{name}", "cert_common_names": [name]})
        policies.append({"id": f"policy:{name}", "rules": [r["id"] for r in prules],
                         "subjects": [f"cn:{name}"]})

    for v in vids:
        party(v, [_rule(f"{v}:write", "ingress", WRITE_MSGS, _own_keys(v)),
                  _rule(f"{v}:read", "ingress", READ_MSGS, _read_keys(v)),
                  _rule(f"{v}:recv", "egress", RECV_MSGS, _read_keys(v)),
                  _rule(f"{v}:serve", "egress", ["query"], _own_keys(v)[:1])])
    h = harness
    party(h, [_rule(f"{h}:write", "ingress", WRITE_MSGS, [SIM_WILDCARD]),
              _rule(f"{h}:read", "ingress", READ_MSGS, [V2V_WILDCARD, SIM_WILDCARD]),
              _rule(f"{h}:recv", "egress", RECV_MSGS, [V2V_WILDCARD, SIM_WILDCARD]),
              _rule(f"{h}:serve", "egress", ["query"], [SIM_WILDCARD])])
    if routers:
        rules.append({"id": "router:all", "permission": "allow", "flows": ["ingress", "egress"],
                      "messages": list(ALL_MSGS), "key_exprs": [V2V_WILDCARD, SIM_WILDCARD]})
        subjects.append({"id": "cn:routers", "cert_common_names": list(routers)})
        policies.append({"id": "policy:routers", "rules": ["router:all"], "subjects": ["cn:routers"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def write_acl(vehicle_ids: Iterable[str], path: str | Path, harness: str = "harness",
              routers: Iterable[str] = ("router",)) -> Path:
    """Write ``{access_control: ...}`` as JSON5 to ``path`` (for ``v2v router --acl``)."""
    vids = list(vehicle_ids)
    cfg = acl_config(vids, harness, routers)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    header = (f"// generated by deploy.acl.write_acl for vehicles {', '.join(vids)}: default deny,\n"
              "// subjects by TLS certificate common name (needs mutual TLS).\n")
    p.write_text(header + json.dumps({"access_control": cfg}, indent=2) + "\n")
    return p
