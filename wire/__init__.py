"""The wire protocol: key expressions, message codecs and Zenoh session set-up.

This is the only place that knows how bytes on the wire look. ``world`` and ``agent``
both import it and never import each other.
"""

from zswarm.wire.messages import (  # noqa: F401
    SCHEMA_VERSION,
    DecodeError,
    Phase,
    RadioDelivery,
    RadioPacket,
    Reference,
    SensorFrame,
    decode_delivery,
    decode_radio,
    decode_reference,
    decode_sensors,
)
