"""Opening the python-can bus a :class:`~drivers.config.BoxConfig` names."""

from __future__ import annotations

from typing import Any

import can

from drivers.config import BoxConfig
from drivers.errors import LinkError
from drivers.vbus import FastVirtualBus


def open_bus(cfg: BoxConfig, filters: list[dict[str, Any]] | None) -> can.BusABC:
    """Open the python-can bus the bench names; failures are a :class:`LinkError`."""
    kwargs = cfg.bus_kwargs()
    where = f"{cfg.source}: box.can: cannot open interface {cfg.can.interface!r} " \
            f"channel {cfg.can.channel!r}"
    try:
        if cfg.can.interface == "virtual":
            kwargs.pop("interface")
            return FastVirtualBus(can_filters=filters, **kwargs)
        return can.Bus(can_filters=filters, **kwargs)
    except (can.CanError, OSError, ImportError, ValueError, TypeError, NotImplementedError) as exc:
        raise LinkError(f"{where}: {type(exc).__name__}: {exc}") from None
