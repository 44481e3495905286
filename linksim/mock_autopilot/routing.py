"""Message routing: each service declares the MAVLink messages it handles, and one table sends
every incoming message to its handler.

A service's ``routes()`` maps message ids to :class:`Route`; :class:`MessageRouter` joins them
(a message id claimed twice is a programming error) and drops what is not addressed to the
vehicle: a ``target_system`` other than 0 and ours, and, for routes addressed to a component,
a ``target_component`` other than 0 and ours (MAVLink's routing rules,
https://mavlink.io/en/guide/routing.html). A handler's exception is recorded as a
``handler_error`` event and never stops the vehicle.
"""

from __future__ import annotations

import traceback
from dataclasses import dataclass
from typing import Any, Callable, Mapping

#: A handler: (message, the link it arrived on, wall time s) -> None.
Handler = Callable[[Any, Any, float], None]


@dataclass(frozen=True)
class Route:
    """Where one message type goes. ``to_component``: drop it unless its ``target_component``
    is 0 or ours; ``to_system`` False: take it whatever its ``target_system`` (PING, which the
    handler answers only when broadcast)."""

    handler: Handler
    to_component: bool = True
    to_system: bool = True


class MessageRouter:
    """The routing table of one vehicle (``system``, ``component``); ``record(kind, **detail)``
    logs handler errors."""

    def __init__(self, system: int, component: int, record: Callable[..., None]):
        self.system, self.component, self.record = system, component, record
        self.routes: dict[int, Route] = {}

    def add(self, routes: Mapping[int, Route]) -> None:
        """Add a service's routes."""
        taken = self.routes.keys() & routes.keys()
        if taken:
            raise ValueError(f"message ids {sorted(taken)} have a handler already")
        self.routes.update(routes)

    def dispatch(self, msg, link, now: float) -> None:
        """Hand ``msg`` to its handler if it has one and is addressed to us."""
        route = self.routes.get(msg.get_msgId())
        if route is None or not self._addressed(msg, route):
            return
        try:
            route.handler(msg, link, now)
        except Exception as err:  # one bad message must never stop the vehicle
            self.record("handler_error", msg=msg.get_type(), error=repr(err),
                        where=traceback.format_exc(limit=3).strip().splitlines()[-1])

    def _addressed(self, msg, route: Route) -> bool:
        system = getattr(msg, "target_system", None)
        if route.to_system and system is not None and system not in (0, self.system):
            return False
        component = getattr(msg, "target_component", None)
        return not route.to_component or component in (None, 0, self.component)
