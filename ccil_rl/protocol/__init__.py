"""The selection protocol (docs/protocol.md): settings are chosen on development seeds from a declared
candidate set (:mod:`~ccil_rl.protocol.select`), recorded (:mod:`~ccil_rl.protocol.record`), and a run on the
held-out seeds stops unless it uses the recorded settings (:mod:`~ccil_rl.protocol.guard`)."""
from ccil_rl.protocol.candidates import Axis, axes_from_config
from ccil_rl.protocol.guard import check_protocol
from ccil_rl.protocol.record import record_path, result_settings

__all__ = ["Axis", "axes_from_config", "check_protocol", "record_path", "result_settings"]
