"""The mission's side of the seam: a scenario's :class:`~aerial_tapearm.scenario.mission.Mission` as a participant of the tick loop.

Per control tick N it waits for the vehicle side's state of tick N (``sim/tick`` N, ``vehicle/odometry``
and ``arm/wrench`` stamped t_N, ``sim/ground_truth`` N) and the arm's state after tick N-1
(``arm/status`` N-1), builds the :class:`~aerial_tapearm.scenario.mission.TickView`, and publishes the
mission's answer: the arm commands tagged N (each with its place among the tick's, a keepalive at
least from tick 2) and ``vehicle/setpoint`` tagged N; the vehicle side flies that setpoint from t_N+1.
In lockstep it answers every tick in order (the vehicle side may already have published N + 1); in
real time it answers the newest, waiting a short grace for the tick's inputs, then deciding with the
newest it has. A driver that restarted (its update count falls
back) makes the mission start the running step again.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from aerial_tapearm.arm.commander import DriverCommand
from aerial_tapearm.bus import keys
from aerial_tapearm.bus.mailbox import Mailbox, TickQueue
from aerial_tapearm.bus.seam import ArmCommandSample, SetpointSample
from aerial_tapearm.control.flight import Setpoint
from aerial_tapearm.nodes.loop import Participant, monotonic_s
from aerial_tapearm.scenario.mission import Mission, TickView

MISSION_NODE = "mission"
REALTIME_INPUT_WAIT_S = 0.004  # real time: how long to wait for a tick's inputs before deciding with the newest, wall s


class MissionSide(Participant):
    """A mission, one decision per control tick.

    Args:
        mission: The scenario's mission.
        node_id: Its id (the node the vehicle side awaits for the setpoint).
        log: Where to say what happens.
    """

    def __init__(self, mission: Mission, *, node_id: str = MISSION_NODE, log: logging.Logger | None = None) -> None:
        self.mission = mission
        self.node_id = node_id
        self.log = log or logging.getLogger("aerial_tapearm.scenario.mission_node")
        self.flying = mission.has_vehicle
        self.box = Mailbox(64)
        self.ticks = TickQueue()
        self.tick_wall = 0.0
        self.odom: dict[int, Any] = {}
        self.wrench: dict[int, Any] = {}
        self.truth: dict[int, Any] = {}
        self.status: dict[int, Any] = {}
        self.answered = 0
        self.prev_tick = 0
        self._again = 0  # a tick the sim published a second time (a node rejoined): its inputs may never all come
        self.last_t_s = 0.0
        self.late_ticks = 0
        self._last_updates = -1

    def attach(self, transport: Any) -> None:
        self.box = Mailbox(64, transport.cond)
        self._pub_cmd = transport.publisher(keys.ARM_COMMAND)
        self._pub_sp = transport.publisher(keys.VEHICLE_SETPOINT)
        transport.subscribe(keys.SIM_TICK, self._on_tick)
        transport.subscribe(keys.ARM_WRENCH, lambda s: self.box.keep(self.wrench, s.stamp_ns, s.value))
        transport.subscribe(keys.SIM_GROUND_TRUTH, lambda s: self.box.keep(self.truth, s.tick, s.value))
        transport.subscribe(keys.ARM_STATUS, lambda s: self.box.keep(self.status, s.tick, s, first=True))
        if self.flying:
            transport.subscribe(keys.VEHICLE_ODOMETRY, lambda s: self.box.keep(self.odom, s.stamp_ns, s.value))

    @property
    def tick(self) -> Any:
        """The tick it answers next (None: none waiting)."""
        return self.ticks.next()

    def _on_tick(self, t: Any) -> None:
        if t.awaited and self.node_id not in t.awaited:
            return
        if self.ticks.put(t):
            self._again = t.tick
        self.tick_wall = monotonic_s()

    def _complete(self, t: Any) -> bool:
        ns = t.stamp_ns
        if ns not in self.wrench or t.tick not in self.truth or (self.flying and ns not in self.odom):
            return False
        if self.prev_tick == 0 or self.prev_tick in self.status:
            return True
        # The sim published this tick again after a node rejoined: a restarted arm never sends the status of the tick
        # its predecessor died in, so the latest status there is stands for it (the step restarts on the new driver's)
        return self._again == t.tick and bool(self.status)

    def ready(self) -> bool:
        t = self.tick
        if t is None:
            return False
        if self._complete(t):
            return True
        return bool(t.realtime and monotonic_s() - self.tick_wall > REALTIME_INPUT_WAIT_S and self.wrench and self.truth and (self.odom or not self.flying))

    def waiting_for(self) -> str:
        t = self.tick
        return "a tick" if t is None else f"the state of tick {t.tick} and the arm's status of tick {self.prev_tick}"

    def step(self) -> None:
        t = self.tick
        ns, k = t.stamp_ns, t.tick
        if not self._complete(t):
            self.late_ticks += 1
        wrench = self.wrench.get(ns) or self.wrench[max(self.wrench)]
        truth = self.truth.get(k) or self.truth[max(self.truth)]
        sample = (self.odom.get(ns) or (self.odom[max(self.odom)] if self.odom else None)) if self.flying else None
        if self.flying and sample is None:
            self.ticks.done(k)
            return  # real time, starting up: no odometry yet (a tick without it would leave a gap in the record); wait for the next tick
        arm = None
        if self.prev_tick:
            st = self.status.get(self.prev_tick) or (self.status[max(self.status)] if self.status else None)
            if st is not None:
                arm = st.state
                if 0 <= self._last_updates and st.updates < self._last_updates and st.updates <= 1:
                    self.log.info("the arm's driver restarted (updates %d -> %d): the running step starts again", self._last_updates, st.updates)
                    self.mission.restart_step()
                self._last_updates = st.updates
        if self.prev_tick and arm is None:
            self.ticks.done(k)
            return  # real time, starting up: no arm state yet; wait for the next tick
        self.answered = k
        self.ticks.done(k)
        self.last_t_s = t.t_s
        out = self.mission.tick(TickView(tick=k, t_s=t.t_s, arm=arm, vehicle=sample, wrench=wrench, truth=truth))
        if out is None:
            self.finished = True
            return
        commands = out.commands or [DriverCommand.simple("keepalive")]  # every tick has one: the arm waits for it
        n = len(commands)
        for i, c in enumerate(commands):
            self._pub_cmd(ArmCommandSample(k, t.t_s, i, n, c))
        sp = Setpoint(np.array(out.setpoint_world_m), velocity_world_m_s=np.array(out.setpoint_velocity_world_m_s))
        self._pub_sp(SetpointSample(k, t.t_s, sp, out.motors_enabled))
        self.prev_tick = k
        for box in (self.odom, self.wrench):
            for old in [s for s in box if s < ns]:
                del box[old]
