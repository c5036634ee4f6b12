"""The router's access-control rules (``zswarm run --auth``), built from :mod:`~zswarm.wire.keys`.

Zenoh's access-control list, default *deny*: agent i may put only on its own keys (its
reference, its radio packets), declare only its own token, subscribe only to its own
inputs (and, with direct radio, the others' packets) and ask for the scenario; the world
may publish every agent's inputs, subscribe to every reference and radio packet, declare
the world's token and serve the scenario; ``watch`` may only see tokens. Every key here
comes from :mod:`~zswarm.wire.keys`, so the rules cannot drift from the keys processes use.
"""

from __future__ import annotations

from zswarm.wire import keys as K

__all__ = ["access_control"]


def _rule(rid: str, flow: str, messages: list[str], key_exprs: list[str]) -> dict:
    return {"id": rid, "permission": "allow", "flows": [flow], "messages": messages, "key_exprs": key_exprs}


def access_control(run: str, n: int) -> dict:
    """Zenoh's ``access_control`` section for run ``run`` with ``n`` agents (users
    ``world``, ``watch``, ``agent-<i>``)."""
    rules, subjects, policies = [], [], []
    world = K.alive(run, "world", 0)
    every_agent = K.alive(run, "agent", "*")

    def grant(user: str, ingress: dict[str, list[str]], egress: dict[str, list[str]]) -> None:
        ids = []
        for flow, table in (("ingress", ingress), ("egress", egress)):
            for msg, key_exprs in table.items():
                rid = f"{user}-{flow}-{msg}"
                rules.append(_rule(rid, flow, [msg], key_exprs))
                ids.append(rid)
        subjects.append({"id": user, "usernames": [user]})
        policies.append({"rules": ids, "subjects": [user]})

    grant(
        "world",
        ingress={
            "put": [K.sensors(run, "*"), K.radio_rx(run, "*"), K.uvdar(run, "*")],
            "declare_subscriber": [K.reference(run, "*"), K.radio_tx(run, "*")],
            "liveliness_token": [world],
            "declare_liveliness_subscriber": [every_agent],
            "liveliness_query": [every_agent],
            "declare_queryable": [K.scenario(run)],
            "reply": [K.scenario(run)],
        },
        egress={
            "put": [K.reference(run, "*"), K.radio_tx(run, "*")],
            # a publisher sends only where it knows of a subscriber: the world must hear of the agents'
            # (declarations are checked by the key they declare: an agent subscribes to agent/<i>/**)
            "declare_subscriber": [K.agent_inputs(run, "*")],
            "liveliness_token": [every_agent],
            "reply": [every_agent],
            "query": [K.scenario(run)],
        },
    )
    grant(
        "watch",
        ingress={"declare_liveliness_subscriber": [K.alive_any(run)], "liveliness_query": [K.alive_any(run)]},
        egress={"liveliness_token": [K.alive_any(run)], "reply": [K.alive_any(run)]},
    )
    for i in range(n):
        grant(
            f"agent-{i}",
            ingress={
                "put": [K.reference(run, i), K.radio_tx(run, i), K.radio_direct(run, i)],
                "declare_subscriber": [K.agent_inputs(run, i), K.radio_direct(run, "*")],
                "liveliness_token": [K.alive(run, "agent", i)],
                "declare_liveliness_subscriber": [world],
                "liveliness_query": [world],
                "query": [K.scenario(run)],
            },
            egress={
                "put": [K.sensors(run, i), K.radio_rx(run, i), K.uvdar(run, i), K.radio_direct(run, "*")],
                "declare_subscriber": [K.reference(run, "*"), K.radio_tx(run, "*"), K.radio_direct(run, "*")],
                "declare_queryable": [K.scenario(run)],
                "liveliness_token": [world],
                "reply": [K.scenario(run), world],
            },
        )
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}
