"""Faults the simulated instrument injects on demand."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from distoxcal.errors import OptionError

__all__ = ["Faults"]


@dataclass(frozen=True)
class Faults:
    """What goes wrong, and when.

    Packets are counted over everything the instrument sends (data packets, retransmissions,
    memory replies), from 1; writes over memory writes.

    Attributes
    ----------
    drop_one_in : int, optional
        Drop each byte sent with probability 1/N (seeded: the same faults every run).
    garbage_every : int, optional
        Send a burst of random bytes (1 to ``garbage_length``) before every Nth packet.
    garbage_length : int
        Longest garbage burst.
    send_twice : bool
        Send every packet twice.
    disconnect_after : int, optional
        Drop the link once, right after packet K.
    wrong_echo_on_write : int, optional
        Memory write K stores (and so echoes) one wrong byte.
    silent_after : int, optional
        After packet K, answer nothing and send nothing for ``silent_for`` seconds (input is lost).
    silent_for : float
        How long the silence lasts.
    seed : int
        Seed of the random faults.

    """

    drop_one_in: int | None = None
    garbage_every: int | None = None
    garbage_length: int = 11
    send_twice: bool = False
    disconnect_after: int | None = None
    wrong_echo_on_write: int | None = None
    silent_after: int | None = None
    silent_for: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("drop_one_in", "garbage_every", "disconnect_after",
                          "wrong_echo_on_write", "silent_after"):
                bad = v is not None and (not isinstance(v, int) or isinstance(v, bool) or v < 1
                                         or (f.name == "drop_one_in" and v < 2))
                if bad:
                    raise OptionError(f.name, v, "a positive integer (at least 2 for "
                                                 "drop_one_in), or None")
        if not isinstance(self.garbage_length, int) or self.garbage_length < 1:
            raise OptionError("garbage_length", self.garbage_length, "a positive integer")
        if not isinstance(self.silent_for, (int, float)) or not math.isfinite(self.silent_for) \
                or self.silent_for < 0:
            raise OptionError("silent_for", self.silent_for, "a non-negative number of seconds")

    @property
    def any(self) -> bool:
        """Whether any fault is on."""
        return any(getattr(self, n) not in (None, False) for n in (
            "drop_one_in", "garbage_every", "send_twice", "disconnect_after",
            "wrong_echo_on_write", "silent_after"))

    @classmethod
    def parse(cls, text: str) -> Faults:
        """Read ``"drop=50,garbage=7,twice,disconnect=20,echo=3,silent=10:2.5,seed=1"``."""
        kw: dict[str, object] = {}
        names = {"drop": "drop_one_in", "garbage": "garbage_every", "disconnect":
                 "disconnect_after", "echo": "wrong_echo_on_write", "seed": "seed",
                 "garbage-length": "garbage_length"}
        for item in filter(None, (t.strip() for t in text.split(","))):
            key, _, value = item.partition("=")
            try:
                if key == "twice" and not value:
                    kw["send_twice"] = True
                elif key == "silent":
                    k, _, t = value.partition(":")
                    kw["silent_after"] = int(k)
                    if t:
                        kw["silent_for"] = float(t)
                elif key in names:
                    kw[names[key]] = int(value)
                else:
                    raise KeyError(key)
            except (KeyError, ValueError):
                raise OptionError("faults", item, "drop=N, garbage=N, garbage-length=N, twice, "
                                  "disconnect=K, echo=K, silent=K[:SECONDS], seed=N") from None
        return cls(**kw)  # type: ignore[arg-type]
