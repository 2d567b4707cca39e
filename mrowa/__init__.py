"""MRÓWA: an emulator of a six-legged walking robot's distributed firmware."""

import os as _os

from mrowa import native as _native

__version__ = "0.1.0"

_native.install()                            # the compiled hot path, if built (mrowa/native.py)

if _os.environ.get("MROWA_IMPORT_LOG"):      # make figures asks which files a run imports
    from mrowa import importlog as _importlog
    _importlog.install(_os.environ["MROWA_IMPORT_LOG"])
