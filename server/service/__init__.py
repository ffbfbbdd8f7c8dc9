"""The application layer: teachd's use cases (``TeachingService``), above the store and the teaching core.

``teaching`` (create, override, block end, assignment), ``trials`` (the trial
post), ``settle`` (judging trials stored before the teacher saw them),
``replay``, ``corrections`` (voiding a trial, unarchiving), ``engines``
(engines by config and their cost), ``compute``
(the pool that runs teachers off the event loop and off every lock),
``sync`` (the same use cases for synchronous callers).
"""

from .base import ServiceOptions
from .compute import ComputePool
from .sync import SyncTeaching
from .teaching import TeachingService
from .trials import TrialsPosted

__all__ = ["ComputePool", "ServiceOptions", "SyncTeaching", "TeachingService", "TrialsPosted"]
