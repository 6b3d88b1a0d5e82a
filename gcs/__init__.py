"""Ground station: teleop, fleet commands, health, envelope, MCAP recorder, UI.

The core (everything but :mod:`gcs.ui` and :mod:`gcs.cli`) assumes no user
interface: it produces typed values and :class:`gcs.alerts.Alert` records that
any front end can show.
"""
