"""zenoh session wrapper: typed publishers, validating inboxes, presence.

- :class:`~onboard.bus.config.BusConfig` (a config Struct, no zenoh import):
  peer mode on loopback by default,
  configurable listen/connect endpoints, multicast scouting off unless asked,
  a short transport lease so a lost drone is noticed in ~1 s (zenoh's default
  lease is 10 s), or a full zenoh JSON5 file for field deployments (TLS,
  access control) under ``config/zenoh/``.
- :class:`Bus`: opens the session; :meth:`Bus.publisher` gives a
  :class:`TypedPublisher`; :meth:`Bus.inbox` a :class:`Inbox` that decodes and
  validates on arrival (malformed, wrong type or version, duplicate or
  out-of-order ``seq`` -> dropped and counted, never raised) and stamps each
  sample with the *receiver's* clock at arrival; :meth:`Bus.presence` tracks
  liveliness tokens.

An inbox either decodes in a callback on a zenoh thread (ground station,
tools) or, *polled*, leaves the samples in a zenoh ring buffer that the
reading thread empties when it reads (:meth:`Inbox.latest`, ``fresh``,
``drain``). The agent's loop uses polled inboxes: a callback would take the
GIL from the loop thread for every sample (and give it back at the next
switch interval at worst); polled, no zenoh thread ever needs the GIL.
Neither way blocks the loop.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Generic, TypeVar

import zenoh

from onboard.bus.codec import Codec, DropCounter, WireFormat
from onboard.bus.config import _FIELD_NAMES, BusConfig, security_problems, tls_files, tls_path_problem
from onboard.configpaths import resolve
from onboard.messages import BusMessage
from onboard.runtime.types import Received

__all__ = ["BusConfig", "zenoh_config", "Bus", "BusError", "TypedPublisher", "Inbox", "Received", "Presence"]

log = logging.getLogger(__name__)

M = TypeVar("M", bound=BusMessage)
Clock = Callable[[], float]


class BusError(RuntimeError):
    """The zenoh session could not be opened or configured (one line)."""


def _as_json(cfg: zenoh.Config) -> dict:
    """The whole zenoh configuration as zenoh's JSON structure."""
    try:
        out = json.loads(str(cfg))
    except ValueError:  # pragma: no cover - str() of a zenoh Config is its JSON
        out = {k: json.loads(cfg.get_json(k)) for k in ("mode", "listen", "connect", "scouting", "transport",
                                                         "access_control")}
    return out if isinstance(out, dict) else {}


def zenoh_config(bc: BusConfig) -> zenoh.Config:
    """The zenoh Config a :class:`~onboard.bus.config.BusConfig` describes.

    Refused (:class:`BusError`, one line naming the file and the field) if it
    reaches beyond loopback without TLS, mutual authentication and access
    control (:func:`~onboard.bus.config.security_problems`), unless
    ``insecure: true``; or if a TLS file it names cannot be used.
    """
    if bc.zenoh_config is not None:
        path = resolve(bc.zenoh_config)
        try:
            cfg = zenoh.Config.from_file(str(path))
        except Exception as exc:  # zenoh raises ZError with a message
            raise BusError(f"{path}: invalid zenoh config: {exc}") from None
        source, field_of = str(path), (lambda f: f)
    else:
        cfg = zenoh.Config()
        source, field_of = "bus", (lambda f: "bus." + _FIELD_NAMES.get(f, f))
        try:
            for key, value in _flat(bc.as_zenoh()):
                cfg.insert_json5(key, json.dumps(value))
        except Exception as exc:
            raise BusError(f"invalid bus setting: {exc}") from None
        if bc.access_control is not None:
            acl_path = resolve(bc.access_control)
            try:
                acl = zenoh.Config.from_file(str(acl_path)).get_json("access_control")
                cfg.insert_json5("access_control", acl)
            except Exception as exc:
                raise BusError(f"{acl_path}: invalid zenoh config (bus.access_control): {exc}") from None
            if not json.loads(acl).get("enabled"):
                raise BusError(f"{acl_path}: bus.access_control names a file whose access_control is not enabled")
    conf = _as_json(cfg)
    problems = security_problems(conf)
    if problems and not bc.insecure:
        field, value, reason = problems[0]
        raise BusError(f"{source}: field '{field_of(field)}' = {value!r}: {reason} (or set bus.insecure: true)")
    if problems:
        log.warning("%s: INSECURE bus (%s): anyone on the network can command the robot", source, problems[0][2])
    for field, tls_path in tls_files(conf):
        why = tls_path_problem(tls_path, private=field.endswith("_private_key"))
        if why is not None:
            raise BusError(f"{source}: field '{field_of(field)}' = {tls_path!r}: {why}")
    return cfg


def _flat(d: dict, prefix: str = "") -> list[tuple[str, object]]:
    """``{"a": {"b": 1}}`` -> ``[("a/b", 1)]``, stopping at the sections zenoh takes whole."""
    out: list[tuple[str, object]] = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and key not in ("transport/link/tls", "access_control", "connect/retry"):
            out.extend(_flat(v, key + "/"))
        else:
            out.append((key, v))
    return out


class _Streams:
    """The ``seq`` streams seen on one key from one sender (issue 17).

    A stream is (last seq, arrival time). A ``seq`` within ``window`` at or
    below a stream's last is a duplicate / out of order; one within
    ``window`` above it continues that stream; anything else starts a new
    stream (at most ``limit``; the least recently fed is forgotten). So a
    stranger's ``seq = 2**62`` is a stream of its own and cannot silence the
    real sender, and a sender that restarts from 0 is accepted at once. A
    stream silent for ``restart_after_s`` is forgotten.
    """

    __slots__ = ("last", "t")

    def __init__(self) -> None:
        self.last: list[int] = []
        self.t: list[float] = []

    def admit(self, seq: int, t_rx: float, window: int, restart_after_s: float, limit: int) -> bool:
        last, t = self.last, self.t
        best = -1
        for k in range(len(last) - 1, -1, -1):
            if t_rx - t[k] >= restart_after_s:
                del last[k], t[k]
                best = -1 if best < 0 else best - 1 if best > k else best
                continue
            d = seq - last[k]
            if -window <= d <= 0:
                return False                      # duplicate / out of order in this stream
            if 0 < d <= window and (best < 0 or last[k] > last[best]):
                best = k
        if best < 0:
            if len(last) >= limit:
                oldest = t.index(min(t))
                del last[oldest], t[oldest]
            last.append(seq)
            t.append(t_rx)
        else:
            last[best], t[best] = seq, t_rx
        return True


class Inbox(Generic[M]):
    """Validated arrivals on one key expression.

    ``latest(key)`` keeps the newest message per concrete key (ζ of each peer,
    teleop); ``drain()`` returns the queue of everything that arrived (commands).

    Sequence numbers are tracked per key *and per sender* (zenoh's
    ``source_info``, which :class:`TypedPublisher` attaches; samples without it
    share one anonymous sender per key), in streams (:class:`_Streams`): a
    ``seq`` at or up to ``seq_window`` below the last of its stream is dropped
    as ``duplicate``; a sender silent for ``restart_after_s`` may start again
    from 0 (0 disables the check: every message counts). Payloads larger than
    the type allows are dropped as ``oversize`` before decoding.
    """

    #: streams kept per key and sender (a stranger's made-up ones included)
    STREAMS = 4
    #: senders kept per inbox (least recently heard forgotten first)
    SENDERS = 64

    def __init__(
        self,
        typ: type[M],
        clock: Clock,
        wire: WireFormat = "msgpack",
        queue: int = 64,
        restart_after_s: float = 1.0,
        on_message: Callable[[Received[M]], None] | None = None,
        seq_window: int = 10_000,
        max_bytes: int | None = None,
    ) -> None:
        self.typ = typ
        self.codec: Codec[M] = Codec(typ, wire, max_bytes)
        self.drops = DropCounter()
        self.received = 0
        self._clock = clock
        self._restart_after_s = restart_after_s
        self._window = int(seq_window)
        self._latest: dict[str, Received[M]] = {}
        self._streams: dict[tuple[str, object], _Streams] = {}
        self._queue: deque[Received[M]] = deque(maxlen=queue)
        self._lock = threading.Lock()
        self._on_message = on_message
        self._sub: zenoh.Subscriber | None = None  # set when polled

    def _poll(self) -> None:
        """Polled mode: decode what waits in the zenoh ring buffer (arrival = now)."""
        sub = self._sub
        if sub is None:
            return
        try:
            while (sample := sub.try_recv()) is not None:
                self._on_sample(sample)
        except Exception:  # noqa: BLE001 - undeclared/closed: nothing more arrives
            self._sub = None

    def _on_sample(self, sample: zenoh.Sample) -> None:
        """zenoh callback: never raises."""
        try:
            t_rx = self._clock()
            if sample.kind != zenoh.SampleKind.PUT:
                return
            si = sample.source_info
            sender = None if si is None else (si.source_id.zid, si.source_id.eid)
            self.feed(str(sample.key_expr), sample.payload.to_bytes(), t_rx, sender)
        except Exception:  # noqa: BLE001 - a callback must never raise into zenoh
            self.drops["error"] += 1
            log.exception("bus callback failed")

    def feed(self, key: str, data: bytes, t_rx: float, sender: object = None) -> Received[M] | None:
        """Decode one payload that arrived on ``key`` at ``t_rx`` (receiver clock)
        from ``sender`` (any hashable id; None: unknown)."""
        msg = self.codec.try_decode(data, self.drops)
        if msg is None:
            return None
        rec = Received(msg, key, t_rx)
        with self._lock:
            if self._restart_after_s > 0:
                track = (key, sender)
                streams = self._streams.get(track)
                if streams is None:
                    if len(self._streams) >= self.SENDERS:
                        self._forget_oldest()
                    streams = self._streams[track] = _Streams()
                if not streams.admit(msg.seq, t_rx, self._window, self._restart_after_s, self.STREAMS):
                    self.drops["duplicate"] += 1
                    return None
            self._latest[key] = rec
            self._queue.append(rec)
            self.received += 1
        if self._on_message is not None:
            self._on_message(rec)
        return rec

    def _forget_oldest(self) -> None:
        oldest = min(self._streams, key=lambda k: max(self._streams[k].t, default=-math.inf))
        del self._streams[oldest]

    def latest(self, key: str) -> Received[M] | None:
        self._poll()
        return self._latest.get(key)

    def latest_all(self) -> dict[str, Received[M]]:
        self._poll()
        with self._lock:
            return dict(self._latest)

    def fresh(self, key: str, now: float, max_age_s: float) -> M | None:
        """Newest message on ``key`` if it arrived within ``max_age_s`` of ``now``."""
        self._poll()
        rec = self._latest.get(key)
        if rec is None or now - rec.t_rx > max_age_s:
            return None
        return rec.msg

    def drain(self) -> list[Received[M]]:
        self._poll()
        with self._lock:
            out = list(self._queue)
            self._queue.clear()
        return out


class TypedPublisher(Generic[M]):
    """Publisher of one message type on one key.

    Each sample carries zenoh's ``source_info`` (this publisher's global id),
    so receivers track ``seq`` per sender (:class:`Inbox`).
    """

    def __init__(self, pub: zenoh.Publisher, typ: type[M], wire: WireFormat) -> None:
        self._pub = pub
        self.codec: Codec[M] = Codec(typ, wire)
        self.key = str(pub.key_expr)
        self.sent = 0
        self.errors = 0
        try:
            self._id = pub.id
        except Exception:  # noqa: BLE001 - an older zenoh without entity ids: no source_info
            self._id = None

    def put(self, msg: M) -> bool:
        """Encode and publish; False (counted) if the session refused it."""
        data = self.codec.encode(msg)
        try:
            if self._id is not None:
                self._pub.put(data, source_info=zenoh.SourceInfo(self._id, self.sent & 0xFFFFFFFF))
            else:
                self._pub.put(data)
        except Exception:  # noqa: BLE001 - closed session etc.: never into the loop
            self.errors += 1
            return False
        self.sent += 1
        return True

    def undeclare(self) -> None:
        try:
            self._pub.undeclare()
        except Exception:  # noqa: BLE001
            pass


class Presence:
    """Set of live liveliness tokens under a key expression, with change events."""

    def __init__(self, clock: Clock, on_change: Callable[[str, bool], None] | None = None) -> None:
        self._alive: dict[str, float] = {}
        self._lock = threading.Lock()
        self._clock = clock
        self._on_change = on_change
        self.events: deque[tuple[float, str, bool]] = deque(maxlen=256)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            key, now = str(sample.key_expr), self._clock()
            alive = sample.kind == zenoh.SampleKind.PUT
            with self._lock:
                if alive:
                    self._alive[key] = now
                else:
                    self._alive.pop(key, None)
                self.events.append((now, key, alive))
            if self._on_change is not None:
                self._on_change(key, alive)
        except Exception:  # noqa: BLE001
            log.exception("presence callback failed")

    def alive(self) -> set[str]:
        with self._lock:
            return set(self._alive)

    def is_alive(self, key: str) -> bool:
        return key in self._alive


class Bus:
    """One zenoh session with typed helpers. Use as a context manager."""

    def __init__(self, cfg: BusConfig | None = None, clock: Clock = time.monotonic) -> None:
        self.cfg = cfg or BusConfig()
        self.robot = self.cfg.robot
        self.clock = clock
        self._session: zenoh.Session | None = None
        self._declared: list[object] = []
        self._lock = threading.Lock()

    # -- lifecycle ---------------------------------------------------------
    def open(self) -> Bus:
        if self._session is None:
            zcfg = zenoh_config(self.cfg)
            try:
                self._session = zenoh.open(zcfg)
            except Exception as exc:
                raise BusError(f"cannot open zenoh session: {exc}") from None
        return self

    def close(self) -> None:
        """Undeclare everything (tokens vanish at once for peers), close session."""
        with self._lock:
            declared, self._declared = self._declared, []
            session, self._session = self._session, None
        for obj in reversed(declared):
            try:
                obj.undeclare()  # type: ignore[attr-defined]
            except Exception:  # noqa: BLE001
                pass
        if session is not None:
            try:
                session.close()
            except Exception:  # noqa: BLE001
                pass

    def __enter__(self) -> Bus:
        return self.open()

    def __exit__(self, *_exc: object) -> None:
        self.close()

    @property
    def session(self) -> zenoh.Session:
        if self._session is None:
            raise BusError("bus is not open")
        return self._session

    @property
    def is_open(self) -> bool:
        return self._session is not None

    def peers(self) -> list[str]:
        """zids of the peers currently connected."""
        return [str(z) for z in self.session.info.peers_zid()]

    def _keep(self, obj: object) -> None:
        with self._lock:
            self._declared.append(obj)

    # -- typed helpers -----------------------------------------------------
    def publisher(self, key: str, typ: type[M], express: bool = True) -> TypedPublisher[M]:
        """Publisher for ``typ`` on ``key`` (express: no batching, lowest latency)."""
        pub = self.session.declare_publisher(
            key, express=express, congestion_control=zenoh.CongestionControl.DROP
        )
        tp = TypedPublisher(pub, typ, self.cfg.wire)
        self._keep(tp)
        return tp

    def inbox(
        self,
        key_expr: str,
        typ: type[M],
        on_message: Callable[[Received[M]], None] | None = None,
        *,
        polled: bool = False,
        buffer: int = 256,
        remote_only: bool = False,
        **kw: float | int,
    ) -> Inbox[M]:
        """Subscribe ``key_expr``, validating arrivals as ``typ``.

        ``polled``: samples wait in a zenoh ring buffer of ``buffer`` samples
        (oldest overwritten) and are decoded by the thread that reads the
        inbox, stamped with its clock at that read; no callback, no zenoh
        thread touching Python. ``on_message`` then runs on the reading thread.
        ``remote_only``: what this session publishes itself never arrives (an
        agent's own ζ on the all-agents key: a third of its decoding per tick).
        """
        box: Inbox[M] = Inbox(typ, self.clock, self.cfg.wire, on_message=on_message, **kw)  # type: ignore[arg-type]
        origin = zenoh.Locality.REMOTE if remote_only else zenoh.Locality.ANY
        if polled:
            if buffer < 1:
                raise ValueError(f"buffer = {buffer!r}: must be >= 1")
            sub = self.session.declare_subscriber(key_expr, zenoh.handlers.RingChannel(buffer), allowed_origin=origin)
            box._sub = sub
        else:
            sub = self.session.declare_subscriber(key_expr, box._on_sample, allowed_origin=origin)
        self._keep(sub)
        return box

    def token(self, key: str) -> zenoh.LivelinessToken:
        """Declare a liveliness token (presence); it vanishes when we close or die."""
        tok = self.session.liveliness().declare_token(key)
        self._keep(tok)
        return tok

    def presence(
        self, key_expr: str, on_change: Callable[[str, bool], None] | None = None
    ) -> Presence:
        """Track liveliness tokens matching ``key_expr`` (existing ones included)."""
        pres = Presence(self.clock, on_change)
        sub = self.session.liveliness().declare_subscriber(key_expr, pres._on_sample, history=True)
        self._keep(sub)
        return pres
