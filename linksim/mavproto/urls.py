"""Connection strings both ends of the link accept.

A pymavlink connection string is ``PREFIX:HOST:PORT`` (``udpin``, ``udpout``, ``udp``,
``udpbcast``, ``tcp``, ``tcpin``) or a serial device path; anything else pymavlink would take
for a serial port (and fail on a machine without pyserial with an unrelated message), so it is
refused up front by the mock (``--url``) and by the bridge (``fly --autopilot``) alike.
"""

from __future__ import annotations

#: Connection-string prefixes (anything else must be a serial device path).
KNOWN_PREFIXES = ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:")


def url_problem(url) -> str | None:
    """What is wrong with connection string ``url`` (one line naming it), or None."""
    if not isinstance(url, str) or not url:
        return f"connection string {url!r}: empty"
    if url.startswith(KNOWN_PREFIXES):
        rest = url.split(":", 1)[1]
        host, sep, port = rest.rpartition(":")
        if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
            return f"connection string '{url}': expected PREFIX:HOST:PORT with a port 0-65535"
        return None
    if url.startswith(("/", "COM")):
        return None
    return (f"connection string '{url}': unknown form; expected udpin:HOST:PORT, udpout:HOST:PORT, "
            f"tcp:HOST:PORT, tcpin:HOST:PORT or a serial device path")
