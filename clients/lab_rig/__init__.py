"""The animal-lab rig client: trial records in, spooled durably, the next level out.

* ``records``: lab field names and aliases -> the daemon's trial body.
* ``sources``: JSON lines / CSV from a file, a followed file, or stdin.
* ``spool``: the SQLite outbox (fsync'd): nothing is lost when the client or the network dies.
* ``sinks``: the level as a stdout line, an atomically written file, or a command.
* ``rig``: ``Rig.report(trial) -> assignment``, the Python API for rig software.
* ``cli``: ``teachd rig``.
"""

from .records import RecordConflict, RecordError, RecordOptions, RigTrial, parse_record
from .rig import Delivery, Rig, RigError, SubjectConfig
from .sinks import CommandSink, FileSink, LineSink, RigAssignment, Sink
from .spool import Spool, SpoolLocked

__all__ = ["CommandSink", "Delivery", "FileSink", "LineSink", "RecordConflict", "RecordError",
           "RecordOptions", "Rig", "RigAssignment", "RigError", "RigTrial", "Sink", "Spool", "SpoolLocked",
           "SubjectConfig", "parse_record"]
