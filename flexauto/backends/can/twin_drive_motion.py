"""The motion of a simulated CiA 402 drive of the twin: the torque each axis produces.

Modes: cyclic synchronous torque (10) applies the target torque; cyclic synchronous position
(8) and interpolated position (7, setpoints in 0x60C1:1, followed while controlword bit 4
is set) run the drive's own position loop (PID on position with the setpoints' velocity as
feed-forward), a new setpoint being interpolated linearly over the interpolation period
(0x60C2, else the SYNC period). The built-in drives in mode 8 run a PD loop with the torque
offset 0x60B2. In quick stop, or with a brake engaged, an axis holds where it stopped.
"""

from __future__ import annotations

from canopen.sdo import SdoAbortedError

from flexauto.backends.can import ds402
from flexauto.backends.can.profile import has_object
from flexauto.backends.can.twin_drive_state import DriveState

__all__ = ["HOLD_DAMPING", "HOLD_STIFFNESS", "POSITION_INTEGRAL", "DriveMotion"]

HOLD_STIFFNESS = 40.0  # drive-internal position loop and holding: kp = 40 x peak [N m/rad]
HOLD_DAMPING = 2.0  # kd = 2 x peak [N m s/rad]
POSITION_INTEGRAL = 8.0  # ki = 8 x kp [N m/(rad s)]: the position loop's integrator


class DriveMotion(DriveState):
    """Setpoints, interpolation and the torque of each axis (a part of
    :class:`~flexauto.backends.can.twin_drive.TwinDrive`)."""

    def torque(self, slot: int, q: float, qd: float) -> float:
        """The joint torque [N m] or force [N] axis ``slot`` produces this cycle."""
        self.q[slot], self.qd[slot] = q, qd
        axis = self.axes[slot]
        u, lim = axis.units, axis.limits
        if u is None or lim is None:
            return 0.0
        peak = lim.torque
        kp, kd = HOLD_STIFFNESS * peak, HOLD_DAMPING * peak
        S = ds402.State
        if self.state is S.OPERATION_ENABLED and self.mode == ds402.MODE_CST:
            tau = u.permille_to_torque(self.torque_cmd[slot])
        elif self.state is S.OPERATION_ENABLED and self.node.profile and self.mode in (7, 8):
            tau = self._position_loop(slot, q, qd, kp, kd)
        elif self.state is S.OPERATION_ENABLED and self.mode == ds402.MODE_CSP:
            target = q if self.position_cmd is None else u.ticks_to_position(self.position_cmd)
            tau = kp * (target - q) - kd * qd + u.permille_to_torque(self.offset_cmd)
        elif self.state is S.QUICK_STOP_ACTIVE or axis.brake:
            hold = self.hold_q[slot]
            if hold is None:
                hold = self.hold_q[slot] = q
            tau = kp * (hold - q) - kd * qd  # quick-stop ramp / brake engaged
        else:
            tau = 0.0
        self.tau[slot] = max(-peak, min(peak, tau))
        return self.tau[slot]

    def _position_loop(self, slot: int, q: float, qd: float, kp: float, kd: float) -> float:
        """The drive's own loop in modes 7 and 8: PID on position, setpoint velocity as
        feed-forward; without a setpoint (or, in mode 7, bit 4 clear) it holds."""
        hold = self.hold_q[slot]
        if hold is None:
            hold = self.hold_q[slot] = q
        dt = self.twin.config.period
        # the target at the end of this physics step, interpolated between setpoints
        ip = self._interpolated(self.twin.now() + dt) if self.following() else None
        target = ip if ip is not None else hold
        prev = self._setpoint_prev if self._setpoint_prev is not None else target
        v_ff = (target - prev) / dt
        self._setpoint_prev = target
        self.hold_q[slot] = target
        e = target - q
        ki = POSITION_INTEGRAL * kp
        limit = self.axes[slot].limits
        peak = limit.torque if limit else 1.0
        self.integral[slot] = max(-peak / ki, min(peak / ki, self.integral[slot] + e * dt))
        return kp * e + kd * (v_ff - qd) + ki * self.integral[slot]

    def _set_setpoint(self, ticks: int) -> None:
        """A new setpoint: the drive interpolates linearly to it over the interpolation
        period (0x60C2, else the SYNC period), from where its target is now."""
        u = self.node.units
        if u is None:
            return
        sp = u.ticks_to_position(ticks)
        if sp == self.setpoint:
            return
        start = self._interpolated(self.twin.now())
        self._ip = (start if start is not None else sp, sp, self.twin.now(), self._ip_period())
        self.setpoint = sp

    def _ip_period(self) -> float:
        """Interpolation period [s]: 0x60C2 value x 10^index where present, else SYNC's."""
        od = self.local.object_dictionary
        if has_object(od, 0x60C2, 2):
            try:
                value = self.local.get_data(0x60C2, 1)[0]
                index = int.from_bytes(self.local.get_data(0x60C2, 2), "little", signed=True)
            except SdoAbortedError:
                value = 0
            if value:
                return float(value * 10.0**index)
        return self.twin.config.period

    def _interpolated(self, t: float) -> float | None:
        """The interpolated target at twin time ``t`` (None before the first setpoint)."""
        if self._ip is None:
            return None
        start, end, t0, period = self._ip
        frac = min(1.0, max(0.0, (t - t0) / period)) if period > 0 else 1.0
        return start + (end - start) * frac
