"""zenoh bus of the FPR: :mod:`~onboard.bus.keys` (key space),
:mod:`~onboard.bus.messages` (one typed msgspec Struct per message: codec,
validation, JSON Schema), :mod:`~onboard.bus.codec` (msgpack/JSON, drop
counting) and :mod:`~onboard.bus.session` (zenoh session wrapper).

``messages``, ``keys`` and ``codec`` do not import zenoh: the GCS recorder and
tools can use them alone.
"""
