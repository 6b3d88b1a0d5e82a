"""zenoh bus of the FPR: :mod:`~onboard.bus.keys` (key space),
:mod:`~onboard.bus.codec` (msgpack/JSON, drop counting) and
:mod:`~onboard.bus.session` (zenoh session wrapper). The messages themselves
(one typed msgspec Struct each: codec, validation, JSON Schema) are the
agent's own types, :mod:`onboard.messages`.

``keys`` and ``codec`` do not import zenoh: the GCS recorder and tools can
use them alone.
"""
