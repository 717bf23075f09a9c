"""The zenoh fleet bridge: a hand daemon on a zenoh network (docs/fleet.md).

* :mod:`handctl.fleet.keys` — the key expressions (``hands/<name>/...``);
* :mod:`handctl.fleet.messages` — what is on them (JSON), in one place for both sides;
* :mod:`handctl.fleet.bridge` — inside ``handctl daemon --zenoh CONFIG``: publishes the
  loop's state and events, a liveliness token, and serves ``rpc/<method>`` through the
  daemon's one :class:`~handctl.daemon.methods.Dispatcher`;
* :mod:`handctl.fleet.client` — :class:`FleetClient`, for planners and ``handctl ctl
  --zenoh``;
* :mod:`handctl.fleet.config` — loading a zenoh config and checking the project's
  locality rules (no multicast scouting).
"""
