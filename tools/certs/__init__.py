"""``fpr-certs``: the robot's small PKI (a CA, one certificate per node).

The zenoh bus of a field deployment runs over mutually authenticated TLS and
authorizes by certificate common name (``config/zenoh/field-tls.json5``):
``gcs`` may command, ``uav<k>`` may publish only its own agent keys, ``sim``
only the simulator's. :mod:`tools.certs.pki` makes those certificates;
``fpr-deploy`` installs them on the Pis (docs/security.md).
"""
