"""The LMS2xx client's queries and settings: status, error list, type, configuration, one
scan on request; continuous mode, variant, configuration writes (read–compare–write, in
installation mode) and units.

A part of `client.LMS2xx` (a mixin: its state is set in `LMS2xx.__init__`).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any

from drivers.lms2xx import protocol as P
from drivers.lms2xx.assembler import ScanAssembler
from drivers.lms2xx.errors import DriverError, ProtocolError, RefusedError
from workbench.scan import ScanBlock

__all__ = ["DeviceInfo", "Settings"]


@dataclass(frozen=True)
class DeviceInfo:
    """What `LMS2xx.info()` learned from the type (3A), status (31) and configuration (74)."""

    url: str
    type: str
    baud: int
    fov_deg: int
    resolution_deg: float
    units: str
    measuring_mode: int
    realtime_indices: bool
    operating_mode: int
    firmware: str
    status: P.StatusByte
    config: bytes

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["config"] = self.config.hex(" ")
        d["status"] = self.status._asdict() | {"severity": self.status.severity}
        return d


class Settings:
    """The queries and state changes of `client.LMS2xx`."""

    # -- queries -------------------------------------------------------------------------
    def status(self) -> P.DeviceStatus:
        """The B1 status telegram (31)."""
        return P.decode_status(
            self._transact(P.request_status(), P.Reply.STATUS, what="status (31)")
        )

    def errors(self) -> list[tuple[int, int]]:
        """The error list (32)."""
        return P.decode_errors(
            self._transact(P.request_errors(), P.Reply.ERRORS, what="error list (32)")
        )

    def type(self) -> str:
        """The type string (3A), e.g. 'LMS200;301063;V02.06 '."""
        self._type = P.decode_type(self._transact(P.request_type(), P.Reply.TYPE, what="type (3A)"))
        return self._type

    def read_config(self) -> P.ConfigBlock:
        """The configuration block (74)."""
        self._config = P.decode_config(
            self._transact(P.request_read_config(), P.Reply.CONFIG, what="read configuration (74)")
        )
        return self._config

    def info(self) -> DeviceInfo:
        """Type, status and configuration, fresh from the device."""
        self._require_connected()
        typ = self._type or self.type()
        st = self.status()
        cfg = self.read_config()
        return DeviceInfo(
            url=self.url,
            type=typ,
            baud=int(self._baud or 0),
            fov_deg=st.fov_deg,
            resolution_deg=st.resolution_deg,
            units=cfg.units,
            measuring_mode=cfg.measuring_mode,
            realtime_indices=cfg.realtime_indices,
            operating_mode=st.operating_mode,
            firmware=st.firmware,
            status=st.status,
            config=cfg.raw,
        )

    def scan(self) -> ScanBlock:
        """One scan on request (30 01), stamped with the host receive time."""
        self._require_connected()
        if self._streaming:
            msg = "scan(): the LMS is streaming; use stream() or stop_continuous() first"
            raise DriverError(msg)
        tel = self._transact(
            P.request_scan(),
            P.Reply.MEASUREMENT,
            what="one scan (30 01)",
            timeout=self.timeout + 2 * self._frame_s(),
        )
        asm = ScanAssembler(
            measuring_mode=self.measuring_mode, clock="host", counters=self._counters
        )
        block = asm.push(tel, time.time())
        if block is None:
            msg = f"one scan (30 01): the LMS sent a B0 the decoder refused: {tel!r}"
            raise ProtocolError(msg)
        return block

    def _mode(
        self, mode: int, what: str, verify_mode: int | None, password: bytes | str = b""
    ) -> None:
        verify = (
            (lambda: self.status().operating_mode == verify_mode)
            if verify_mode is not None
            else None
        )
        tel = self._change(
            P.request_mode(mode, password),
            P.Reply.MODE,
            what=what,
            timeout=self.mode_timeout + (2 * self._frame_s() if self._streaming else 0.0),
            verify=verify,
        )
        if tel is not None:
            code = P.decode_mode_reply(tel)
            if code == 1:
                msg = f"{what}: the LMS refused the password {password!r} (A0 01)"
                raise RefusedError(msg)
            if code != 0:
                msg = (
                    f"{what}: the LMS refused (A0 {code:02X}: LMS fault); read its error list (32)"
                )
                raise RefusedError(msg)

    def start_continuous(self) -> None:
        """`20 24`: the LMS streams every complete scan."""
        self._require_connected()
        if self._streaming:
            return
        self._mode(P.Mode.CONTINUOUS, "start continuous output (20 24)", P.Mode.CONTINUOUS)
        self._streaming = True

    def stop_continuous(self) -> None:
        """`20 25`: back to values on request; scans still arriving are discarded."""
        self._require_connected()
        if not self._streaming:
            return
        self._mode(P.Mode.REQUEST, "stop continuous output (20 25)", P.Mode.REQUEST)
        self._streaming = False
        self._stash = [
            (t, h)
            for t, h in self._stash
            if not (isinstance(t, P.Telegram) and t.command == P.Reply.MEASUREMENT)
        ]

    def set_variant(self, fov_deg: float, res_deg: float) -> None:
        """`3B`: 180°/1°, 180°/0.5°, 100°/1°, 100°/0.5° or 100°/0.25° (180°/0.25° is refused)."""
        self._require_connected()
        request = P.request_variant(fov_deg, res_deg)
        st = self.status()
        if (st.fov_deg, st.resolution_deg) == (fov_deg, res_deg):
            return
        if self._streaming:  # the LMS stops sending data when the variant changes midstream
            self.stop_continuous()
        what = f"set variant {fov_deg:g} deg / {res_deg:g} deg (3B)"
        tel = self._change(
            request,
            P.Reply.VARIANT,
            what=what,
            timeout=self.mode_timeout,
            verify=lambda: (
                (self.status().fov_deg, self.status().resolution_deg) == (fov_deg, res_deg)
            ),
        )
        if tel is None:
            return
        ok, fov, res = P.decode_variant_reply(tel)
        if not ok:
            msg = (
                f"the LMS refused the variant {fov_deg:g} deg / {res_deg:g} deg (BB 00; it keeps "
                f"{fov} deg / {res:g} deg): 0.25 deg needs a 100 deg field of view, and an "
                "LMS291-S14 refuses 3B altogether"
            )
            raise RefusedError(msg)

    def write_config(self, config: P.ConfigBlock) -> None:
        """Read–compare–write the configuration (77, in installation mode) and verify it.

        Nothing is written when the device already holds `config` (each write wears the EEPROM).
        """
        self._require_connected()
        current = self.read_config()
        if current.raw == config.raw:
            return
        if self._streaming:
            self.stop_continuous()
        password = self.password or "SICK_" + (self._type or "LMS")[:3]
        self._mode(P.Mode.INSTALLATION, "installation mode (20 00)", None, password)
        try:
            tel = self._change(
                P.request_write_config(config),
                P.Reply.CONFIG_WRITTEN,
                what="write configuration (77)",
                timeout=self.config_timeout,
                verify=None,
            )
            assert tel is not None
            ok, echo = P.decode_config_written(tel)
            if not ok:
                msg = f"write configuration (77): the LMS rejected the block (F7 00): {config.raw.hex(' ')}"
                raise RefusedError(msg)
            if echo and echo != config.raw:
                msg = f"write configuration (77): the echo {echo.hex(' ')} differs from what was sent {config.raw.hex(' ')}"
                raise ProtocolError(msg)
        finally:
            self._mode(P.Mode.REQUEST, "leave installation mode (20 25)", P.Mode.REQUEST)
        check = self.read_config()
        if check.raw != config.raw:
            msg = f"write configuration (77): the LMS reports {check.raw.hex(' ')} after writing {config.raw.hex(' ')}"
            raise ProtocolError(msg)

    def set_units(self, units: str) -> None:
        """Range units 'cm' (to 81.82 m) or 'mm' (to 8.182 m in the 13-bit modes)."""
        self._require_connected()
        cfg = self.read_config()
        self.write_config(cfg.with_(units=units))
