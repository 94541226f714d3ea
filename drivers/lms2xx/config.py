"""The LMS291's settings as a config section (`[lms]` of `configs/robot/*.toml`): scan variant,
units, link speed, mirror rate. A plain dataclass: the composition root reads the file."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from workbench.schema import ConfigValueError, spec

__all__ = ["LMSConfig"]


@dataclass(frozen=True)
class LMSConfig:
    """LMS291 settings: scan variant, units, link speed."""

    field_of_view_deg: Literal[100, 180]
    resolution_deg: Literal[0.25, 0.5, 1.0]
    units: Literal["cm", "mm"]
    baud: Literal[9600, 19200, 38400, 500000]
    scan_rate_hz: float = field(default=75.0, metadata=spec(lo=0.0, hi=100.0, lo_open=True))

    def __post_init__(self) -> None:
        if self.field_of_view_deg == 180 and self.resolution_deg == 0.25:
            raise ConfigValueError(
                "resolution_deg",
                "0.25 deg is only available with field_of_view_deg = 100 (the LMS291 refuses 180/0.25)",
            )

    @property
    def n_beams(self) -> int:
        return round(self.field_of_view_deg / self.resolution_deg) + 1
