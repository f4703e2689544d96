"""quadrig: soft-tissue-aware rigs from optical motion capture.

A thin Python face over the Rust core (``quadrig._core``); every public
function and class of the core is re-exported here.
"""

from . import _core
from ._core import *  # noqa: F403

__version__ = _core.__version__
