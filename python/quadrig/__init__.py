"""quadrig: soft-tissue-aware rigs from optical motion capture.

A thin Python face over the Rust core (``quadrig._core``); every public
function and class of the core is re-exported here.

Long fits release the GIL. ``fit_body(..., progress=FitProgress())`` can be
polled from another thread (``segments_done``, ``segments_total``,
``fraction``, ``iterations``, ``stage``, ``segment``) and stopped with
``progress.cancel()``, after which ``fit_body`` raises ``quadrig.Cancelled``
(an ``Exception``, not a ``ValueError``).
"""

from . import _core
from ._core import *  # noqa: F403

__version__ = _core.__version__
