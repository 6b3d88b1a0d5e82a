"""The bus's role table as zenoh access control (``access_control`` section).

One table for every node of the robot (each node enforces it on what it
receives, *ingress*, and on what it sends, *egress*), subjects matched by
the TLS certificate's common name (``fpr-certs`` makes them):

| subject  | may publish (ingress put)                        | receives (egress put)            |
|----------|--------------------------------------------------|----------------------------------|
| ``gcs``  | ``fpr/*/command``, ``fpr/*/teleop``              | everything under ``fpr/**``      |
| ``uav<k>`` | ``fpr/*/agent/<k-1>/**`` (ζ, telemetry, acks, its liveliness token) | peers' ζ and tokens, teleop, commands |
| ``sim``  | ``fpr/*/sim/**``                                 | everything under ``fpr/**``      |

Declarations (subscribers, liveliness subscribers and queries) are allowed
between fleet members on ``fpr/**``: they carry no data, the puts they ask
for are checked on both sides. Anything else — another CN, no certificate,
another key, a ``delete`` — is denied (``default_permission: deny``).
``config/zenoh/field-tls.json5`` holds this table for the default robot
(n = 3; ``fpr-certs acl --agents N`` prints it for another n; a test keeps
the shipped file equal to :func:`access_control`).
"""

from __future__ import annotations

from typing import Any

from .pki import agent_cn

__all__ = ["access_control"]

_R = "fpr/*"


def access_control(n_agents: int) -> dict[str, Any]:
    """The ``access_control`` section for a robot of ``n_agents`` agents."""
    rules: list[dict[str, Any]] = [
        {"id": "declare", "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
         "flows": ["ingress", "egress"], "permission": "allow", "key_exprs": ["fpr/**"]},
        {"id": "read-all", "messages": ["put", "liveliness_token", "reply"], "flows": ["egress"],
         "permission": "allow", "key_exprs": ["fpr/**"]},
        {"id": "read-agent", "messages": ["put", "liveliness_token", "reply"], "flows": ["egress"],
         "permission": "allow",
         "key_exprs": [f"{_R}/agent/*/info", f"{_R}/agent/*/alive", f"{_R}/teleop", f"{_R}/command"]},
        {"id": "write-gcs", "messages": ["put"], "flows": ["ingress"], "permission": "allow",
         "key_exprs": [f"{_R}/command", f"{_R}/teleop"]},
        {"id": "write-sim", "messages": ["put"], "flows": ["ingress"], "permission": "allow",
         "key_exprs": [f"{_R}/sim/**"]},
    ]
    subjects: list[dict[str, Any]] = [{"id": "gcs", "cert_common_names": ["gcs"]},
                                      {"id": "sim", "cert_common_names": ["sim"]}]
    policies: list[dict[str, Any]] = [
        {"id": "gcs", "rules": ["declare", "read-all", "write-gcs"], "subjects": ["gcs"]},
        {"id": "sim", "rules": ["declare", "read-all", "write-sim"], "subjects": ["sim"]},
    ]
    for i in range(n_agents):
        cn = agent_cn(i)
        rules.append({"id": f"write-{cn}", "messages": ["put", "liveliness_token", "reply"], "flows": ["ingress"],
                      "permission": "allow", "key_exprs": [f"{_R}/agent/{i}/**"]})
        subjects.append({"id": cn, "cert_common_names": [cn]})
        policies.append({"id": cn, "rules": ["declare", "read-agent", f"write-{cn}"], "subjects": [cn]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}
