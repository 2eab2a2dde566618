"""The IoT link: every UAV broadcasts its state at a fixed rate; each copy to each neighbour may be lost or late.

All delivery events are drawn before the flight (they do not depend on the state carried), so the simulation loop
only looks up, per step, which broadcast of each neighbour is the newest one a UAV has received.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LinkParams:
    """Broadcast rate and the quality of the Wi-Fi link between the IoT boards."""

    rate: float = 10.0  # Hz, broadcasts per UAV
    latency: float = 0.05  # s, smallest delivery delay
    jitter: float = 0.02  # s, extra delay, uniform in [0, jitter]
    loss: float = 0.02  # probability that one copy of a message is lost
    max_age: float = 1.0  # s, a neighbour state older than this is ignored


@dataclass(frozen=True)
class LinkSchedule:
    """Who has heard whom, per simulation step."""

    latest: np.ndarray  # (S, N, N) int: step at which the newest state of j received by i by step k was sent; -1: none
    sent: int  # messages sent (one per broadcast and receiver)
    delivered: int
    delays: np.ndarray  # (delivered,) delay of each delivered message, s

    @property
    def loss_rate(self) -> float:
        return 1.0 - self.delivered / self.sent if self.sent else 0.0


def schedule(params: LinkParams, n_uavs: int, steps: int, dt: float, rng: np.random.Generator) -> LinkSchedule:
    """Draw every broadcast's fate for ``steps`` steps of ``dt`` seconds; the diagonal is the UAV itself (no delay)."""
    period = 1.0 / params.rate
    phase = rng.uniform(0.0, period, n_uavs)  # the boards are not synchronised
    count = int(np.ceil(steps * dt / period)) + 1
    t_send = phase[:, None] + period * np.arange(count)[None, :]  # (N, B)
    shape = (n_uavs, n_uavs, count)  # receiver, sender, broadcast
    lost = rng.random(shape) < params.loss
    delay = params.latency + params.jitter * rng.random(shape)
    send_step = np.broadcast_to(np.floor(t_send / dt).astype(np.int64)[None], shape)
    arrive_step = np.ceil((t_send[None] + delay) / dt - 1e-9).astype(np.int64)
    off_diagonal = ~np.eye(n_uavs, dtype=bool)
    ok = ~lost & (send_step < steps) & off_diagonal[:, :, None]
    latest = np.full((steps, n_uavs, n_uavs), -1, dtype=np.int64)
    for i, j in zip(*np.nonzero(off_diagonal)):
        keep = ok[i, j]
        if not keep.any():  # every copy lost (loss = 1): i never hears j
            continue
        arrive, sent = arrive_step[i, j, keep], send_step[i, j, keep]
        order = np.argsort(arrive, kind="stable")
        newest = np.maximum.accumulate(sent[order])  # late copies never replace newer states
        idx = np.searchsorted(arrive[order], np.arange(steps), side="right") - 1
        latest[:, i, j] = np.where(idx >= 0, newest[np.maximum(idx, 0)], -1)
    latest[:, np.arange(n_uavs), np.arange(n_uavs)] = np.arange(steps)[:, None]
    sent = int(((send_step < steps) & off_diagonal[:, :, None]).sum())
    return LinkSchedule(latest, sent, int(ok.sum()), delay[ok])
