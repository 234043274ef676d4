"""One diagnostic_msgs/DiagnosticArray of one status, as every dacsac node publishes on /diagnostics
(REP 107 style: name "<node>: <what>", hardware_id the node's fully qualified name, string values)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


def status_array(node: Any, what: str, level: bytes, message: str,
                 values: Mapping[str, Any]) -> DiagnosticArray:
    """The array to publish: one status of ``node`` at ``level`` (OK / WARN / ERROR) with ``values``
    (turned into strings), stamped with the node's clock."""
    status = DiagnosticStatus()
    status.name = f"{node.get_name()}: {what}"
    status.hardware_id = node.get_fully_qualified_name()
    status.level, status.message = level, message
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    msg = DiagnosticArray()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.status = [status]
    return msg
