"""The object dictionary access of a simulated node of the twin (SDO reads and writes).

SDO reads of the live objects (statusword, mode, actual values) are answered from the
node's state; SDO writes of the controlword, the mode, heartbeat settings and setpoints go
to it, so SDO and PDO access see the same drive. Like real drives the node refuses to remap
a PDO that is enabled or whose mapping count was not cleared first (abort 0x06040043), to
map an object its dictionary marks unmappable (0x06040041) or does not have (0x06020000),
or more than 64 bits (0x06040042). SDO requests are recorded, and counted during cyclic
operation.
"""

from __future__ import annotations

from canopen.objectdictionary import ODVariable
from canopen.sdo import SdoAbortedError

from flexauto.backends.can.pdo import Key
from flexauto.backends.can.profile import has_object
from flexauto.backends.can.twin_drive_heartbeat import DriveHeartbeat
from flexauto.backends.can.twin_drive_motion import DriveMotion

__all__ = ["DriveObjects"]


class DriveObjects(DriveMotion, DriveHeartbeat):
    """The live objects and the SDO callbacks (a part of
    :class:`~flexauto.backends.can.twin_drive.TwinDrive`)."""

    def _value(self, key: Key) -> int | None:
        """Live value of a mapped or SDO-read object."""
        index, sub = key
        if index == 0x6041:
            return self.statusword()
        if index == 0x6061:
            return self.mode
        u = self.node.units
        if u is None:
            return None
        if index == 0x6064:
            return u.position_to_ticks(self.q[0])
        if index == 0x606C:
            return u.velocity_to_ticks(self.qd[0])
        if index == 0x6077:
            return u.torque_to_permille(self.tau[0])
        if index == 0x2110 and 1 <= sub <= len(self.axes):
            ax = self.axes[sub - 1].units
            assert ax is not None
            return ax.position_to_ticks(self.q[sub - 1])
        return None

    def _on_read(self, index: int, subindex: int, od: object) -> int | None:
        return self._value((index, subindex))

    def _on_write(self, index: int, subindex: int, od: object, data: bytes) -> None:
        if index == 0x6040:
            self.controlword(int.from_bytes(data, "little"))
        elif index == 0x6060:
            self.set_mode(int.from_bytes(data, "little", signed=True))
        elif index == 0x1017:
            self.heartbeat_ms = int.from_bytes(data, "little")
        elif index == 0x1016 and subindex:
            self._set_consumer(subindex, int.from_bytes(data, "little"))
        elif (index == 0x60C1 and subindex == 1) or index == 0x607A:
            self._set_setpoint(int.from_bytes(data, "little", signed=True))
        elif any(index in r for r in self._pdo_objects):
            self._check_remap(index, subindex, data)
            self._dirty = True

    def _check_remap(self, index: int, subindex: int, data: bytes) -> None:
        """Refuse mapping changes as drives do: entries only while sub-index 0 is 0 and the
        PDO is disabled (COB-ID bit 31 set), abort 0x06040043 otherwise; an entry naming a
        missing object 0x06020000, an unmappable one 0x06040041; more than 64 bits
        0x06040042."""
        mapping = index in self._pdo_objects[1] or index in self._pdo_objects[3]
        if not mapping or (subindex == 0 and data == b"\x00"):
            return
        cob = int.from_bytes(self.local.get_data(index - 0x200, 1), "little")
        count = self.local.get_data(index, 0)[0]
        if not cob & 0x8000_0000 or (subindex and count):
            self.twin.remap_refusals += 1
            raise SdoAbortedError(0x06040043)
        od = self.local.object_dictionary
        value = int.from_bytes(data, "little")
        if subindex and value >> 16:
            obj_index, obj_sub = value >> 16, value >> 8 & 0xFF
            if not has_object(od, obj_index, obj_sub):
                self.twin.remap_refusals += 1
                raise SdoAbortedError(0x06020000)
            obj = od[obj_index]
            var = obj if isinstance(obj, ODVariable) else obj[obj_sub]
            if not var.pdo_mappable:
                self.twin.remap_refusals += 1
                raise SdoAbortedError(0x06040041)
        if subindex == 0 and value:
            bits = sum(
                int.from_bytes(self.local.get_data(index, s), "little") & 0xFF
                for s in range(1, value + 1)
            )
            if bits > 64:
                self.twin.remap_refusals += 1
                raise SdoAbortedError(0x06040042)

    def _on_sdo_request(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) >= 4 and data[0] & 0xE0 in (0x20, 0x40):  # initiate download / upload
            index = int.from_bytes(bytes(data[1:3]), "little")
            self.twin.sdo_requests.append((self.node.node_id, index, data[3]))
        if self.twin.cycles:
            self.twin.sdo_during_cyclic += 1  # drives answer, but PDO timing suffers
