"""The add-on's error boundary and where it writes files.

``reports_errors`` wraps an operator's ``execute`` (or ``invoke``/``modal``):
any ``Exception`` becomes ``self.report({'ERROR'}, message)`` and
``{'CANCELLED'}``, never a traceback. It is the one boundary of every
operator; what keeps the scene unchanged on failure is each operator's own
order of work (read and validate, write files to a staging folder, then
change the scene; see ``fitting`` and ``importer``).

``output_path`` resolves a file path given to an operator (``//`` relative
to the saved .blend) and refuses the ones it cannot write sensibly.
"""

import functools
import os


class OutputPathError(ValueError):
    """An output path the add-on will not write to."""


def error_text(e):
    """One line for an error: the message of errors meant for users
    (ValueError, OSError and their kind), else the type too (a bug)."""
    msg = str(e).strip() or type(e).__name__
    return msg if isinstance(e, ValueError | OSError) else f"{type(e).__name__}: {msg}"


def _guarded(self, context, method, args):
    try:
        return method(self, context, *args)
    except Exception as e:
        cleanup = getattr(self, "_on_error", None)
        if cleanup is not None:
            try:
                cleanup(context)
            except Exception:  # the first error is the one to report
                pass
        self.report({"ERROR"}, error_text(e))
        return {"CANCELLED"}


def reports_errors(method):
    """Operator method decorator: report any exception, return CANCELLED.
    ``self._on_error(context)`` (if defined) runs first, to stop timers and
    jobs. Blender checks the number of arguments of ``execute(self, context)``
    and ``invoke``/``modal(self, context, event)``, so the wrapper keeps it."""
    if method.__code__.co_argcount == 2:

        def run(self, context):
            return _guarded(self, context, method, ())
    else:

        def run(self, context, event):
            return _guarded(self, context, method, (event,))

    return functools.wraps(method)(run)


def output_path(path, what):
    """The absolute file path for ``path`` (``//`` = the .blend's folder).
    Raises ``OutputPathError`` for an empty path, a folder, or ``//`` in an
    unsaved file (which would write into whatever the current folder is)."""
    import bpy

    if not path or not str(path).strip():
        raise OutputPathError(f"{what}: no file path given")
    path = str(path)
    if path.startswith("//") and not bpy.data.filepath:
        raise OutputPathError(
            f"{what}: {path} is relative to the .blend file, which is not saved yet: "
            "save it or give an absolute path"
        )
    full = os.path.abspath(bpy.path.abspath(path))
    if path.endswith(("/", os.sep)) or os.path.isdir(full):
        raise OutputPathError(f"{what}: {full} is a folder, not a file name")
    return full
